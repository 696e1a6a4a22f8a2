"""Fuzzers of every file format the product reads (a short run; ``make fuzz`` runs them long).

Inputs: real files of each format (``formats.seeds``) mutated at the byte level, and structured
mutations that put hostile values where numbers and strings stand (NaN, ±inf, 10**400, null,
"NaN", "5_0.15", nesting thousands deep, empty ids, huge arrays). The promise checked for every
case is ``formats.run_case``'s: a typed one-line error naming the file, or a result with only
finite, bounded values — never another exception, never a hang.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fuzz import formats

#: ``make fuzz`` without atheris runs these tests with GDGACO_FUZZ_SCALE times more examples
SCALE = max(1, int(os.environ.get("GDGACO_FUZZ_SCALE", "1")))


def fuzz(examples: int) -> settings:
    return settings(deadline=None, suppress_health_check=list(HealthCheck), max_examples=examples * SCALE)


# --- generic byte mutations of a seed ---------------------------------------------------------
@st.composite
def mutated(draw, name: str) -> bytes:
    data = bytearray(draw(st.sampled_from(formats.seeds(name))))
    for _ in range(draw(st.integers(1, 8))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "splice", "truncate"]))
        i = draw(st.integers(0, max(len(data) - 1, 0)))
        if op == "flip" and data:
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            data[i:i] = draw(st.sampled_from([b"[", b"{", b"\x00", b"\"", b"-", b"e999", b"nan", b"\n", b"_", b"\t"]))
        elif op == "delete" and data:
            del data[i:i + draw(st.integers(1, 16))]
        elif op == "splice" and data:
            j = draw(st.integers(0, len(data) - 1))
            data[i:i] = data[j:j + draw(st.integers(1, 64))]
        elif op == "truncate":
            del data[i:]
    return bytes(data)


# --- hostile values where numbers stand --------------------------------------------------------
HOSTILE_TEXT = ["nan", "NaN", "inf", "-inf", "1e39", "1e400", "-1e300", "5_0.15", "0x10", "1_000", "", " ",
                "٣", "1e-320", "-0", "99999999999999999999", "+", "1.2.3", "NULL"]
HOSTILE_JSON = [None, "NaN", float("nan"), float("inf"), 10**400, -1e300, True, [], {}, "5_0.15", 2**64, -1]
HOSTILE_TOML = ["nan", "inf", "-inf", "1e308", "-1e300", "9223372036854775807", "-9223372036854775808", '""',
                '"NaN"', "[]", "{}", "0", "-1", "1e-320", "true", '"' + "x" * 300 + '"', "[" * 400 + "]" * 400]


@st.composite
def plan_documents(draw) -> bytes:
    doc = json.loads(draw(st.sampled_from(formats.seeds("plan"))))
    deep = None
    for _ in range(draw(st.integers(1, 4))):
        node, key = _random_slot(draw, doc)
        if node is None:
            break
        node[key] = draw(st.sampled_from(HOSTILE_JSON + ["@deep@"]))
        if node[key] == "@deep@":
            deep = draw(st.sampled_from([10, 1000, 100_000]))
    text = json.dumps(doc, allow_nan=True, default=str)
    if deep is not None:  # nesting thousands deep, written as text (json.dumps would recurse)
        text = text.replace('"@deep@"', "[" * deep + "]" * deep)
    return text.encode()


def _random_slot(draw, doc):
    """A (container, key) inside ``doc`` chosen by walking down at random."""
    node, key = None, None
    cur = doc
    for _ in range(draw(st.integers(1, 6))):
        if isinstance(cur, dict) and cur:
            k = draw(st.sampled_from(sorted(cur)))
        elif isinstance(cur, list) and cur:
            k = draw(st.integers(0, len(cur) - 1))
        else:
            break
        node, key, cur = cur, k, cur[k]
    return node, key


@st.composite
def wpl_documents(draw) -> bytes:
    lines = draw(st.sampled_from(formats.seeds("wpl"))).decode().splitlines()
    for _ in range(draw(st.integers(1, 4))):
        n = draw(st.integers(1, max(1, len(lines) - 1)))
        cols = lines[n].split("\t")
        cols[draw(st.integers(0, len(cols) - 1))] = draw(st.sampled_from(HOSTILE_TEXT))
        lines[n] = "\t".join(cols)
    return ("\n".join(lines) + "\n").encode()


_TOML_VALUE = re.compile(r"^(\s*[A-Za-z0-9_]+\s*=\s*)([^\n#]*)", re.MULTILINE)


@st.composite
def toml_documents(draw, name: str) -> bytes:
    text = draw(st.sampled_from(formats.seeds(name))).decode()
    slots = list(_TOML_VALUE.finditer(text))
    for _ in range(draw(st.integers(1, 4))):
        if not slots:
            break
        m = draw(st.sampled_from(slots))
        text = text[:m.start(2)] + draw(st.sampled_from(HOSTILE_TOML)) + text[m.end(2):]
        slots = list(_TOML_VALUE.finditer(text))
    return text.encode()


@st.composite
def obstacle_documents(draw) -> bytes:
    """Obstacle tables written from scratch, every key at a random (often hostile) value."""
    kinds = {"cylinder": ["lat_deg", "lon_deg", "radius_m", "bottom_amsl_m", "top_amsl_m"],
             "sphere": ["lat_deg", "lon_deg", "alt_amsl_m", "radius_m"],
             "box": ["south_deg", "west_deg", "north_deg", "east_deg"],
             "moving": ["lat_deg", "lon_deg", "vx_m_s", "vy_m_s", "vz_m_s", "radius_m", "start_time_s",
                        "alt_amsl_m", "height_m"]}
    number = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                       st.sampled_from(HOSTILE_TOML), st.floats(-100, 100).map(repr))
    out = []
    for i in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(sorted(kinds) + ["polygon"]))
        ident = draw(st.sampled_from(['"a"', '""', f'"{i}"', '"\\u0000"', '"  "']))
        out.append(f"[[{kind}]]\nid = {ident}")
        if kind == "polygon":
            pts = draw(st.lists(st.tuples(st.floats(50.0, 50.2), st.floats(8.4, 8.7)), min_size=0, max_size=8))
            out.append("vertices = [" + ", ".join(f"[{a!r}, {b!r}]" for a, b in pts) + "]")
        else:
            for key in kinds[kind]:
                if draw(st.booleans()) or key in ("lat_deg", "lon_deg", "radius_m"):
                    out.append(f"{key} = {draw(number)}")
    return ("\n".join(out) + "\n").encode()


@st.composite
def dem_files(draw) -> bytes:
    """Small GeoTIFFs: random shapes, dtypes, nodata, pixel sizes, origins and extreme values."""
    dtype = draw(st.sampled_from(["int16", "float32", "float64", "uint8", "int32"]))
    ny, nx = draw(st.integers(1, 30)), draw(st.integers(1, 30))
    base = np.linspace(0, 500, ny * nx).reshape(ny, nx)
    special = draw(st.lists(st.sampled_from([np.nan, np.inf, -np.inf, 1e30, -1e30, 1e39, -32768, 0, 9000, 1e5]),
                            max_size=5))
    heights = base.copy()
    if dtype.startswith("float"):
        with np.errstate(all="ignore"):
            for k, v in enumerate(special):
                heights.flat[(k * 7919) % heights.size] = v
    nodata = draw(st.sampled_from([None, -32768.0, 0.0, float("nan")] if dtype.startswith("float")
                                  else [None, 0.0]))
    pixel = draw(st.sampled_from([1 / 1200, 1 / 3600, 1e-9, 0.5, 10.0]))
    west = draw(st.sampled_from([8.5, -180.0, 179.99, 0.0]))
    north = draw(st.sampled_from([50.1, 90.0, -89.99, 89.99]))
    with np.errstate(all="ignore"):
        data = formats.small_geotiff(heights.astype(dtype), nodata=nodata, dtype=dtype, pixel_deg=pixel,
                                     west=west, north=north)
    if draw(st.booleans()):  # and damage the header or the strips
        raw = bytearray(data)
        for _ in range(draw(st.integers(1, 6))):
            i = draw(st.integers(0, len(raw) - 1))
            raw[i] = draw(st.integers(0, 255))
        data = bytes(raw)
    return data


# --- the tests ------------------------------------------------------------------------------
@fuzz(60)
@given(data=st.one_of(mutated("plan"), plan_documents()))
def test_fuzz_plan_files(data):
    formats.run_case("plan", data)


@fuzz(60)
@given(data=st.one_of(mutated("wpl"), wpl_documents()))
def test_fuzz_wpl_files(data):
    formats.run_case("wpl", data)


@fuzz(40)
@given(data=st.one_of(mutated("obstacles"), toml_documents("obstacles"), obstacle_documents()))
def test_fuzz_obstacle_files(data):
    formats.run_case("obstacles", data)


@fuzz(40)
@given(data=st.one_of(mutated("scenario"), toml_documents("scenario")))
def test_fuzz_scenario_files(data):
    formats.run_case("scenario", data)


@fuzz(40)
@given(data=st.one_of(mutated("config"), toml_documents("config")))
def test_fuzz_config_files(data):
    formats.run_case("config", data)


@fuzz(25)
@given(data=st.one_of(mutated("dem"), dem_files()))
def test_fuzz_dem_files(data):
    formats.run_case("dem", data)


@pytest.mark.parametrize("name", sorted(formats.TARGETS))
def test_fuzz_seeds_are_valid_files(name):
    """The starting points of mutation are accepted whole (else the fuzzers test only errors)."""
    for data in formats.seeds(name):
        assert formats.run_case(name, data) is True


REGRESSIONS = sorted((formats.REPO / "tests" / "fuzz" / "regressions").glob("*.bin"))


@pytest.mark.parametrize("path", REGRESSIONS, ids=[p.stem for p in REGRESSIONS])
def test_fuzz_regressions(path):
    """Inputs the long runs found (``<target>-<what>.bin``), kept so they stay fixed."""
    formats.run_case(path.stem.split("-", 1)[0], path.read_bytes())
