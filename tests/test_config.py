"""Tests for frictionfem.block.config (on frictionfem.schema): schema, validation, overrides, files, round trip."""

from __future__ import annotations

import dataclasses
import math
import pickle
import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frictionfem.friction import LAWS

from frictionfem.block import config as C
from frictionfem.block.config import (
    DEFAULTS,
    Config,
    ConfigError,
    Friction,
    Geometry,
    apply_overrides,
    describe,
    load_config,
    parse_override,
    schema,
    validate,
)

# The defaults stated in the specification, written out independently of the module.
EXPECTED_DEFAULTS = {
    "meta": {"name": "", "description": "", "source": ""},
    "geometry": {"L": 4.0, "H": 1.0, "h": 0.1, "rod_band": 0.05},
    "material": {
        "E": 1.0,
        "nu": 0.34,
        "rho": 1.0,
        "eta1": 1.41,
        "eta2": 1.41,
        "viscous_form": "deviatoric",
        "plane": "strain",
    },
    "friction": {"law": "hyperbolic", "mu_S": 0.38, "mu_K": 0.1, "v_c": 4.81e-4, "contact": "unilateral"},
    "loading": {
        "P_ext": 0.006,
        "V": 2.83e-5,
        "n_slip_events": 3,
        "U_max": 0.2,
        "ramp_time": 20.0,
        "preload_time": 20.0,
        "wave_check": "warn",
    },
    "mesh": {"element_size": 0.025, "z_fine": 0.3, "max_aspect": 8.0},
    "solver": {
        "integrator": "implicit",
        "scheme": "bdf2",
        "theta": 0.75,
        "dt_max": 2.0,
        "dt_min": 1e-6,
        "adaptive": True,
        "resolve_fronts": False,
        "accuracy": "converged",
        "rtol": 5e-4,
        "friction_tol": 1e-10,
        "max_iter": 100,
        "blas_threads": 1,
        "cfl": 0.5,
        "max_steps": 5_000_000,
    },
    "output": {"dir": "", "vtk": True, "vtk_interval": 10.0, "vtk_compression": "zlib", "plots": True,
               "history_every": 1, "xt_every": 1, "xt_max_mb": 256.0},
    "fronts": {"threshold": 1e-6, "smoothing": 0.25},
}


def refused(raw) -> str:
    """Validate ``raw``, expect a ConfigError and return its message."""
    with pytest.raises(ConfigError) as info:
        validate(raw)
    return str(info.value)


# ---------------------------------------------------------------------------
# 1. defaults
# ---------------------------------------------------------------------------


def test_defaults_match_specification():
    cfg = validate({})
    assert cfg.to_dict() == EXPECTED_DEFAULTS
    # the types are exact: floats are floats, ints ints (matters for TOML output)
    for section, keys in EXPECTED_DEFAULTS.items():
        for key, value in keys.items():
            assert type(cfg.get(f"{section}.{key}")) is type(value), f"{section}.{key}"
    assert Config() == cfg
    assert validate({s: {} for s in EXPECTED_DEFAULTS}) == cfg


def test_h_resolves_to_a_tenth_of_H_and_follows_H():
    assert validate({}).geometry.h == pytest.approx(0.1)
    cfg = validate({"geometry": {"H": 2.5}})
    assert isinstance(cfg.geometry.h, float)
    assert cfg.geometry.h == pytest.approx(0.25)
    assert Geometry(H=3.0).h == pytest.approx(0.3)
    # an explicit h is kept
    assert validate({"geometry": {"H": 2.5, "h": 0.7}}).geometry.h == 0.7
    assert validate({"geometry": {"h": 0}}).geometry.h == 0.0


def test_ints_accepted_for_floats_and_converted():
    cfg = validate({"material": {"E": 2, "nu": 0}, "geometry": {"L": 10}})
    assert cfg.material.E == 2.0 and type(cfg.material.E) is float
    assert type(cfg.material.nu) is float and type(cfg.geometry.L) is float
    assert "E = 2.0" in cfg.to_toml()


def test_defaults_and_schema_agree_with_validated_defaults():
    sch = schema()
    cfg = validate({})
    flat = {f"{s}.{k}": v for s, d in cfg.to_dict().items() for k, v in d.items()}
    # the optional keys chosen by solver.accuracy are absent by default (to_dict leaves them out)
    assert [k for k in sch if k not in ("mesh.z_growth", "solver.front_steps")] == list(flat)
    assert cfg.mesh.z_growth is None and cfg.solver.front_steps is None
    for key, spec in sch.items():
        typ, default, description, allowed = spec  # unpackable 4-tuple
        assert description and allowed and typ
        if key in ("geometry.h", "mesh.z_growth", "solver.front_steps"):
            assert default is None
        else:
            assert default == flat[key], key
        section, name = key.split(".")
        assert DEFAULTS[section][name] == default
    assert sch["friction.law"].allowed.count('"') == 2 * len(LAWS)  # every registered law, quoted
    assert "mu_S" in sch["friction.mu_K"].allowed


def test_describe_is_markdown_table_of_every_key():
    text = describe()
    lines = text.strip().splitlines()
    assert lines[0].replace(" ", "") == "|key|type|default|allowed|meaning|"
    assert set(lines[1]) <= set("|-: ")
    body = lines[2:]
    assert len(body) == len(schema())
    for line, (key, spec) in zip(body, schema().items()):
        assert line.startswith("|") and line.endswith("|")
        assert f"`{key}`" in line and spec.allowed in line and spec.description in line
    assert "0.1*H" in text


def test_error_type_and_pickling():
    assert issubclass(ConfigError, ValueError)
    with pytest.raises(ConfigError) as info:
        validate({"friction": {"mu_K": 1.0}})
    clone = pickle.loads(pickle.dumps(info.value))
    assert str(clone) == str(info.value)


# ---------------------------------------------------------------------------
# 2. invalid configurations
# ---------------------------------------------------------------------------

INVALID = [
    # (id, raw, key that must be named, fragment of the allowed range/values, offending value text)
    ("mu_K>mu_S", {"friction": {"mu_K": 0.5}}, "friction.mu_K", "friction.mu_S", "0.5"),
    ("mu_K>mu_S both set", {"friction": {"mu_S": 0.2, "mu_K": 0.3}}, "friction.mu_K", "0.2", "0.3"),
    ("nu>0.5", {"material": {"nu": 0.7}}, "material.nu", "nu < 0.5", "0.7"),
    ("nu=0.5", {"material": {"nu": 0.5}}, "material.nu", "nu < 0.5", "0.5"),
    ("nu<=-1", {"material": {"nu": -1}}, "material.nu", "-1 < nu", "-1"),
    ("E=0", {"material": {"E": 0}}, "material.E", "E > 0", "0"),
    ("E<0", {"material": {"E": -3.0}}, "material.E", "E > 0", "-3.0"),
    ("h<0", {"geometry": {"h": -0.1}}, "geometry.h", "0 <= h", "-0.1"),
    ("h>H", {"geometry": {"h": 1.5}}, "geometry.h", "h <= geometry.H", "1.5"),
    ("h>H changed", {"geometry": {"H": 0.5, "h": 0.6}}, "geometry.h", "geometry.H = 0.5", "0.6"),
    ("rod_band>H", {"geometry": {"rod_band": 2.0}}, "geometry.rod_band", "geometry.H", "2.0"),
    ("L too big", {"geometry": {"L": 1e4}}, "geometry.L", "<= 1000", "10000.0"),
    ("P_ext=0", {"loading": {"P_ext": 0.0}}, "loading.P_ext", "0 < P_ext", "0.0"),
    ("P_ext<0", {"loading": {"P_ext": -0.001}}, "loading.P_ext", "0 < P_ext", "-0.001"),
    ("P_ext>0.1E", {"loading": {"P_ext": 0.2}}, "loading.P_ext", "0.1*material.E", "0.2"),
    ("P_ext>0.1E via E", {"material": {"E": 0.01}}, "loading.P_ext", "0.1*material.E", "0.006"),
    ("V too fast", {"loading": {"V": 0.02}}, "loading.V", "<= 0.01", "0.02"),
    ("n_slip_events=0", {"loading": {"n_slip_events": 0}}, "loading.n_slip_events", "1 <=", "0"),
    ("element_size>H/4", {"mesh": {"element_size": 0.3}}, "mesh.element_size", "geometry.H/4", "0.3"),
    ("element_size>H/4 via H", {"geometry": {"H": 0.05}}, "mesh.element_size", "geometry.H", "0.025"),
    ("element_size>L/2", {"geometry": {"L": 0.04, "H": 1.0}}, "mesh.element_size", "geometry.L/2", "0.025"),
    ("unknown key", {"friction": {"mu_k": 0.2}}, "friction.mu_k", "mu_K", "friction.mu_k"),
    ("unknown section", {"frction": {"mu_K": 0.2}}, "frction", "friction", "frction"),
    ("section not a table", {"material": 3}, "material", "known keys", "3"),
    ("string for float", {"material": {"E": "big"}}, "material.E", "E > 0", "'big'"),
    ("list for float", {"material": {"rho": [1.0]}}, "material.rho", "rho > 0", "[1.0]"),
    ("bool for float", {"friction": {"mu_S": True}}, "friction.mu_S", "0 < mu_S <= 10", "True"),
    ("bool for int", {"solver": {"max_iter": True}}, "solver.max_iter", "1 <= max_iter", "True"),
    ("float for int", {"loading": {"n_slip_events": 2.5}}, "loading.n_slip_events", "<= 1000", "2.5"),
    ("integral float for int", {"solver": {"max_iter": 50.0}}, "solver.max_iter", "<= 10000", "50.0"),
    ("int for bool", {"output": {"vtk": 1}}, "output.vtk", "true or false", "1"),
    ("int for str", {"meta": {"name": 7}}, "meta.name", "string", "7"),
    ("law not allowed", {"friction": {"law": "coulomb"}}, "friction.law", '"amontons"', "'coulomb'"),
    ("integrator not allowed", {"solver": {"integrator": "rk4"}}, "solver.integrator", '"explicit"', "'rk4'"),
    ("plane not allowed", {"material": {"plane": "Strain"}}, "material.plane", '"stress"', "'Strain'"),
    ("wave_check not allowed", {"loading": {"wave_check": "yes"}}, "loading.wave_check", '"off"', "'yes'"),
    ("dt_min>=dt_max", {"solver": {"dt_min": 2.0}}, "solver.dt_min", "solver.dt_max = 2.0", "2.0"),
    ("dt_min>dt_max", {"solver": {"dt_min": 0.1, "dt_max": 0.01}}, "solver.dt_min", "dt_max", "0.1"),
    ("theta<0.5", {"solver": {"theta": 0.4}}, "solver.theta", "0.5 <= theta <= 1", "0.4"),
    ("friction_tol too big", {"solver": {"friction_tol": 0.01}}, "solver.friction_tol", "< 0.01", "0.01"),
    ("NaN", {"friction": {"v_c": math.nan}}, "friction.v_c", "v_c > 0", "nan"),
    ("inf", {"loading": {"U_max": math.inf}}, "loading.U_max", "U_max > 0", "inf"),
    ("huge int for float", {"solver": {"dt_max": 10**400}}, "solver.dt_max", "dt_max > 0", "000"),
    ("threshold=0", {"fronts": {"threshold": 0.0}}, "fronts.threshold", "threshold > 0", "0.0"),
    ("smoothing<element_size", {"fronts": {"smoothing": 0.01}}, "fronts.smoothing", "mesh.element_size", "0.01"),
    ("smoothing<element_size via mesh", {"mesh": {"element_size": 0.25}, "fronts": {"smoothing": 0.2}},
     "fronts.smoothing", "mesh.element_size = 0.25", "0.2"),
]


@pytest.mark.parametrize(
    "raw, key, allowed_fragment, value_text", [case[1:] for case in INVALID], ids=[case[0] for case in INVALID]
)
def test_invalid_config_refused_with_key_range_and_value(raw, key, allowed_fragment, value_text):
    message = refused(raw)
    assert key in message
    assert allowed_fragment in message
    assert value_text in message


def test_unknown_key_message_lists_known_keys():
    message = refused({"friction": {"mu_k": 0.2}})
    for known in ("law", "mu_S", "mu_K", "v_c"):
        assert known in message
    assert "did you mean friction.mu_K" in message
    message = refused({"bogus": {}})
    for section in C.SECTIONS:
        assert section in message


def test_all_problems_reported_at_once():
    message = refused({"material": {"nu": 0.9, "E": "x"}, "friction": {"law": "?"}, "foo": {}})
    for key in ("material.nu", "material.E", "friction.law", "foo"):
        assert key in message
    with pytest.raises(ConfigError) as info:
        validate({"material": {"nu": 0.9, "E": "x"}})
    assert len(info.value.problems) == 2


def test_non_mapping_and_non_string_keys_refused():
    with pytest.raises(ConfigError):
        validate([("friction", {})])
    assert "friction" in refused({"friction": {1: 2}})


def test_boundaries_that_are_allowed():
    cfg = validate(
        {
            "geometry": {"h": 1.0, "rod_band": 1.0, "L": 1000, "H": 1.0},
            "friction": {"mu_K": 0.38, "mu_S": 0.38},
            "material": {"nu": -0.99, "eta1": 0, "eta2": 0},
            "loading": {"P_ext": 0.1, "V": 0.01, "n_slip_events": 1000, "ramp_time": 0},
            "mesh": {"element_size": 0.25},
            "solver": {"theta": 1.0, "cfl": 1.0, "max_iter": 1},
        }
    )
    assert cfg.friction.mu_K == cfg.friction.mu_S
    assert cfg.mesh.element_size == 0.25


def test_direct_construction_is_validated():
    with pytest.raises(ConfigError, match=r"friction\.mu_K"):
        Friction(mu_K=0.5)
    with pytest.raises(ConfigError, match=r"loading\.P_ext"):
        Config(material=C.Material(E=0.001))
    with pytest.raises(ConfigError, match=r"friction"):
        Config(friction={"mu_K": 0.1})
    with pytest.raises(ConfigError, match=r"friction\.mu_S"):
        dataclasses.replace(validate({}).friction, mu_S=-1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        validate({}).friction.mu_K = 0.2  # type: ignore[misc]


# ---------------------------------------------------------------------------
# get / replace
# ---------------------------------------------------------------------------


def test_get_and_replace():
    cfg = validate({})
    assert cfg.get("friction.mu_K") == 0.1
    assert cfg.get("friction") is cfg.friction
    with pytest.raises(ConfigError, match=r"friction\.mu_k"):
        cfg.get("friction.mu_k")
    with pytest.raises(ConfigError):
        cfg.get("mu_K")

    new = cfg.replace(**{"friction.mu_K": 0.2, "loading.n_slip_events": 5})
    assert new.friction.mu_K == 0.2 and new.loading.n_slip_events == 5
    assert cfg.friction.mu_K == 0.1  # original untouched
    assert new.material == cfg.material

    with pytest.raises(ConfigError, match=r"friction\.mu_K"):
        cfg.replace(**{"friction.mu_K": 0.9})
    with pytest.raises(ConfigError, match=r"solver\.nope"):
        cfg.replace(**{"solver.nope": 1})
    with pytest.raises(ConfigError, match=r"solver\.max_iter"):
        cfg.replace(**{"solver.max_iter": "10"})  # replace() does not parse strings

    # h is stored resolved; None re-resolves it against the new H
    assert cfg.replace(**{"geometry.H": 2.0}).geometry.h == pytest.approx(0.1)
    assert cfg.replace(**{"geometry.H": 2.0, "geometry.h": None}).geometry.h == pytest.approx(0.2)


# ---------------------------------------------------------------------------
# 3. overrides
# ---------------------------------------------------------------------------


def test_parse_override_typed_values():
    assert parse_override("friction.law=exponential") == ("friction", "law", "exponential")
    assert parse_override("loading.P_ext=0.004") == ("loading", "P_ext", 0.004)
    assert parse_override("output.vtk=false") == ("output", "vtk", False)
    assert parse_override("solver.max_iter=50") == ("solver", "max_iter", 50)
    assert parse_override(" solver.rtol = 1e-4 ") == ("solver", "rtol", 1e-4)
    assert parse_override('meta.name="a = b"') == ("meta", "name", "a = b")
    assert parse_override("meta.name=my run") == ("meta", "name", "my run")
    # a string key keeps the text even if it reads as another TOML type
    assert parse_override("meta.name=2024") == ("meta", "name", "2024")
    assert parse_override("meta.description=true") == ("meta", "description", "true")
    # a number key given a non-number keeps the raw string (refused later by validate)
    assert parse_override("loading.V=fast") == ("loading", "V", "fast")
    # an attempt to smuggle extra TOML is not interpreted
    assert parse_override("loading.V=1\nother = 2")[2] == "1\nother = 2"


def test_overrides_list_form(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text('[friction]\nlaw = "amontons"\n[geometry]\nL = 8.0\n')
    cfg = load_config(
        path,
        [
            "friction.law=exponential",
            "loading.P_ext=0.004",
            "output.vtk=false",
            "geometry.H=2",
            "solver.max_iter=7",
            "solver.max_iter=8",  # later wins
        ],
    )
    assert cfg.friction.law == "exponential"
    assert cfg.loading.P_ext == 0.004
    assert cfg.output.vtk is False
    assert cfg.geometry.H == 2.0 and cfg.geometry.L == 8.0
    assert cfg.geometry.h == pytest.approx(0.2)  # h not in the file: follows the overridden H
    assert cfg.solver.max_iter == 8


def test_overrides_dict_form(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text("[friction]\nmu_K = 0.05\n")
    cfg = load_config(path, {"friction.mu_K": 0.2, "output.dir": str(tmp_path), "material.E": 2})
    assert cfg.friction.mu_K == 0.2
    assert cfg.output.dir == str(tmp_path)
    assert cfg.material.E == 2.0
    assert load_config(path, {}).friction.mu_K == 0.05
    assert load_config(path).friction.mu_K == 0.05


def test_apply_overrides_does_not_mutate_input():
    raw = {"friction": {"mu_K": 0.05}}
    out = apply_overrides(raw, ["friction.mu_K=0.2", "solver.theta=0.6"])
    assert raw == {"friction": {"mu_K": 0.05}}
    assert out == {"friction": {"mu_K": 0.2}, "solver": {"theta": 0.6}}


@pytest.mark.parametrize(
    "override, named",
    [
        ("friction.mu_K", "friction.mu_K"),  # no '='
        ("mu_K=0.2", "mu_K=0.2"),  # no dot
        ("=0.2", "=0.2"),
        (".mu_K=0.2", ".mu_K=0.2"),
        ("friction.=0.2", "friction.=0.2"),
        ("friction.mu_K.x=0.2", "friction.mu_K.x"),
        ("friction.mu_k=0.2", "friction.mu_k"),  # unknown key
        ("frction.mu_K=0.2", "frction"),  # unknown section
    ],
)
def test_malformed_override_refused(tmp_path, override, named):
    path = tmp_path / "run.toml"
    path.write_text("")
    with pytest.raises(ConfigError) as info:
        load_config(path, [override])
    assert named in str(info.value)


def test_malformed_override_forms_refused():
    with pytest.raises(ConfigError, match=r"friction\.nope"):
        apply_overrides({}, {"friction.nope": 1})
    with pytest.raises(ConfigError, match="list"):
        apply_overrides({}, "friction.mu_K=0.2")  # a bare string is not a list
    with pytest.raises(ConfigError):
        apply_overrides({}, [3])


def test_override_with_bad_value_names_key(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text("")
    with pytest.raises(ConfigError) as info:
        load_config(path, ["material.nu=0.5"])
    assert "material.nu" in str(info.value) and "nu < 0.5" in str(info.value)
    with pytest.raises(ConfigError, match=r"loading\.V"):
        load_config(path, ["loading.V=fast"])


# ---------------------------------------------------------------------------
# 4. files
# ---------------------------------------------------------------------------


def test_load_config_from_file(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text(
        """
[meta]
name = "baseline"

[geometry]
L = 6.0
H = 1.5

[friction]
law = "exponential"
mu_K = 0.2

[solver]
max_iter = 20
"""
    )
    cfg = load_config(path)
    assert cfg.meta.name == "baseline"
    assert cfg.geometry.L == 6.0 and cfg.geometry.h == pytest.approx(0.15)
    assert cfg.friction.law == "exponential" and cfg.friction.mu_K == 0.2
    assert cfg.solver.max_iter == 20
    assert cfg.material == validate({}).material
    assert load_config(str(path)) == cfg


def test_load_config_missing_file(tmp_path):
    path = tmp_path / "nowhere" / "run.toml"
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(path) in str(info.value)


def test_load_config_directory(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_config(tmp_path)
    assert str(tmp_path) in str(info.value)


def test_load_config_bad_toml(tmp_path):
    path = tmp_path / "bad.toml"
    text = "[friction]\nmu_K = = 0.2\n"
    path.write_text(text)
    with pytest.raises(tomllib.TOMLDecodeError) as parser:
        tomllib.loads(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(parser.value) in str(info.value)
    assert str(path) in str(info.value)


def test_load_config_not_utf8(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"[meta]\nname = \"\xff\xfe\"\n")
    with pytest.raises(ConfigError, match="UTF-8"):
        load_config(path)


def test_load_config_invalid_value_names_file_and_key(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text("[friction]\nmu_S = 0.1\nmu_K = 0.2\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message and "friction.mu_K" in message and "friction.mu_S = 0.1" in message
    assert info.value.problems and "friction.mu_K" in info.value.problems[0]


# ---------------------------------------------------------------------------
# 5. round trip
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "raw",
    [
        {},
        {"geometry": {"H": 2.0}},
        {
            "meta": {"name": 'quote " and \\ back', "description": "line1\nline2 ünïcode", "source": "x"},
            "geometry": {"L": 7.3, "H": 0.9, "h": 0.123456789012345, "rod_band": 0.05},
            "material": {"E": 3, "nu": -0.2, "viscous_form": "full", "plane": "stress"},
            "friction": {"law": "amontons", "mu_S": 0.5, "mu_K": 0.1 + 0.2},
            "loading": {"P_ext": 0.01, "n_slip_events": 17, "wave_check": "off"},
            "mesh": {"element_size": 0.05},
            "solver": {"integrator": "explicit", "dt_min": 1e-9, "max_steps": 123},
            "output": {"dir": "runs/x", "vtk": False, "plots": False, "history_every": 10},
        },
    ],
)
def test_round_trip_through_toml(raw):
    cfg = validate(raw)
    text = cfg.to_toml()
    back = validate(tomllib.loads(text))
    assert back == cfg
    assert validate(cfg.to_dict()) == cfg
    assert tomllib.loads(text) == cfg.to_dict()
    assert hash(back) == hash(cfg)


def test_round_trip_through_file(tmp_path):
    cfg = validate({"friction": {"law": "exponential"}, "geometry": {"H": 3.0}})
    path = tmp_path / "out.toml"
    path.write_text(cfg.to_toml())
    assert load_config(path) == cfg


# ---------------------------------------------------------------------------
# 6. property test: validate never fails with anything but a well-named ConfigError
# ---------------------------------------------------------------------------

_KNOWN_KEYS = sorted({k for cls in C.SECTIONS.values() for k in cls.keys()})
_SECTION_NAMES = st.sampled_from([*C.SECTIONS, "bogus", "Friction", "solver2", "x"])
_KEY_NAMES = st.sampled_from([*_KNOWN_KEYS, "bogus", "mu_k", "e", "dt", "L2"])
_CHOICES = sorted({c for keys in C.SCHEMA.values() for spec in keys.values() if spec.options for c in spec.options})

_scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e-3, max_value=2.0),  # mostly plausible magnitudes, some valid
    st.sampled_from([0.0, -0.0, 0.5, 1.0, 1e-6, 1e300, -1e300, 5e-324]),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.integers(min_value=-2, max_value=2000),
    st.sampled_from([10**400, -(10**400)]),
    st.text(max_size=12),
    st.sampled_from(_CHOICES),
    st.booleans(),
    st.none(),
)
_values = st.one_of(
    _scalars,
    st.lists(_scalars, max_size=3),
    st.dictionaries(st.text(max_size=4), _scalars, max_size=2),
)
_junk_sections = st.dictionaries(
    _SECTION_NAMES,
    st.one_of(st.dictionaries(_KEY_NAMES, _values, max_size=6), _scalars),
    max_size=6,
)


def _fl(lo, hi, **kw):
    return st.floats(min_value=lo, max_value=hi, **kw)


# Values inside each key's own range (written from the specification, not from the
# module), so that the success branch is exercised; cross-field checks may still fail.
_PLAUSIBLE = {
    "meta": {k: st.text(max_size=8) for k in ("name", "description", "source")},
    "geometry": {
        "L": _fl(0.1, 1000),
        "H": _fl(0.1, 1000),
        "h": st.one_of(st.none(), _fl(0, 2)),
        "rod_band": _fl(0, 2),
    },
    "material": {
        "E": st.one_of(_fl(1e-3, 1e6), st.integers(1, 10)),
        "nu": _fl(-1, 0.5, exclude_min=True, exclude_max=True),
        "rho": _fl(1e-3, 1e3),
        "eta1": _fl(0, 10),
        "eta2": _fl(0, 10),
        "viscous_form": st.sampled_from(["deviatoric", "full"]),
        "plane": st.sampled_from(["strain", "stress"]),
    },
    "friction": {
        "law": st.sampled_from(list(LAWS)),
        "mu_S": _fl(0.01, 10),
        "mu_K": _fl(0, 1),
        "v_c": _fl(1e-9, 1),
        "contact": st.sampled_from(["unilateral", "bilateral"]),
    },
    "loading": {
        "P_ext": _fl(1e-6, 0.1),
        "V": _fl(1e-9, 0.01),
        "n_slip_events": st.integers(1, 1000),
        "U_max": _fl(1e-6, 1),
        "ramp_time": _fl(0, 100),
        "preload_time": _fl(1e-3, 100),
        "wave_check": st.sampled_from(["warn", "error", "off"]),
    },
    "mesh": {"element_size": _fl(1e-3, 0.3), "z_growth": _fl(1.0, 1.6), "z_fine": _fl(0.01, 1.5),
             "max_aspect": _fl(1.0, 20.0)},
    "solver": {
        "integrator": st.sampled_from(["implicit", "explicit"]),
        "scheme": st.sampled_from(["bdf2", "theta"]),
        "theta": _fl(0.5, 1),
        "dt_max": _fl(1e-3, 10),
        "dt_min": _fl(1e-12, 1e-2),
        "rtol": _fl(0, 1, exclude_min=True, exclude_max=True),
        "friction_tol": _fl(0, 1e-2, exclude_min=True, exclude_max=True),
        "max_iter": st.integers(1, 10000),
        "cfl": _fl(0, 1, exclude_min=True),
        "blas_threads": st.integers(1, 4),
        "max_steps": st.integers(1, 10**9),
        "adaptive": st.booleans(),
        "resolve_fronts": st.booleans(),
        "front_steps": _fl(-1.0, 100.0),
        "accuracy": st.sampled_from(["converged", "survey", "fast"]),
    },
    "output": {
        "dir": st.text(max_size=8),
        "vtk": st.booleans(),
        "vtk_interval": _fl(1e-3, 100),
        "vtk_compression": st.sampled_from(["zlib", "none"]),
        "plots": st.booleans(),
        "history_every": st.integers(1, 100),
        "xt_every": st.integers(1, 100),
        "xt_max_mb": _fl(1e-3, 1e4),
    },
    "fronts": {"threshold": _fl(1e-12, 1), "smoothing": _fl(1e-3, 2)},
}
_plausible_sections = st.fixed_dictionaries(
    {},
    optional={
        section: st.fixed_dictionaries({}, optional=keys) for section, keys in _PLAUSIBLE.items()
    },
)
_sections = st.one_of(_junk_sections, _plausible_sections)


def test_plausible_table_covers_the_schema():
    assert {f"{s}.{k}" for s, keys in _PLAUSIBLE.items() for k in keys} == set(schema())


def _tokens(raw) -> set[str]:
    tokens = {s for s in raw}
    for section, body in raw.items():
        if isinstance(body, dict):
            tokens |= {f"{section}.{key}" for key in body}
    return tokens


@settings(max_examples=300, deadline=None)
@given(_sections)
def test_validate_returns_config_or_well_named_error(raw):
    try:
        cfg = validate(raw)
    except ConfigError as exc:
        message = str(exc)
        assert any(token in message for token in _tokens(raw)), message
        for problem in exc.problems:
            assert any(token in problem for token in _tokens(raw)), problem
        return
    # success: only known sections/keys were given, and their values were taken
    assert isinstance(cfg, Config)
    for section, body in raw.items():
        assert section in C.SECTIONS and isinstance(body, dict)
        for key, value in body.items():
            assert key in C.SECTIONS[section].keys()
            got = cfg.get(f"{section}.{key}")
            if value is None:  # only the optional geometry.h accepts None
                assert key == "h" and got == pytest.approx(0.1 * cfg.geometry.H)
            elif isinstance(value, bool):
                assert got is value
            else:
                assert got == value and not isinstance(got, bool)
    assert validate(cfg.to_dict()) == cfg
    assert validate(tomllib.loads(cfg.to_toml())) == cfg


def test_every_registered_law_is_a_friction_law_choice():
    for law in LAWS:
        assert validate({"friction": {"law": law}}).friction.law == law
    assert all(f'"{law}"' in schema()["friction.law"].allowed for law in LAWS)


def test_fronts_section():
    cfg = validate({"fronts": {"threshold": 1e-5, "smoothing": 0.5}})
    assert cfg.fronts.threshold == 1e-5 and cfg.fronts.smoothing == 0.5
    assert cfg.get("fronts.smoothing") == 0.5
    message = refused({"fronts": {"smoothing": 0.01}})
    assert message.startswith("fronts.smoothing = 0.01 is out of range; allowed: smoothing >= mesh.element_size")


def test_a_law_registered_later_is_a_choice_of_block_and_oned(monkeypatch):
    from frictionfem import friction
    from frictionfem.oned.config import validate as validate_oned

    monkeypatch.setitem(friction.REGISTRY, "newlaw", friction.REGISTRY["linear"])
    assert validate({"friction": {"law": "newlaw"}}).friction.law == "newlaw"
    assert validate_oned({"friction": {"law": "newlaw"}}).friction.law == "newlaw"
    assert '"newlaw"' in describe()


@pytest.mark.parametrize("module", ["frictionfem.oned.config", "frictionfem.asperity.config",
                                    "frictionfem.granular.shear.config"])
def test_every_model_config_shares_the_framework(module):
    """The other models' configs are built by the same schema: frozen, hashable, picklable,
    get/replace/round trip, unknown keys refused with a hint."""
    import importlib

    from frictionfem.schema import SchemaConfig

    m = importlib.import_module(module)
    cfg = m.validate({})
    assert isinstance(cfg, SchemaConfig) and m.ConfigError is ConfigError
    assert pickle.loads(pickle.dumps(cfg)) == cfg and hash(cfg) == hash(m.validate(cfg.to_dict()))
    assert m.validate(tomllib.loads(cfg.to_toml())) == cfg
    section, key = next((s, k) for s, keys in m.SCHEMA.items() for k, spec in keys.items() if spec.kind == "float"
                        and spec.default is not None)
    assert cfg.get(f"{section}.{key}") == getattr(getattr(cfg, section), key)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(getattr(cfg, section), key, 1.0)
    with pytest.raises(ConfigError, match=rf"unknown key {section}\.{key}x"):
        m.validate({section: {key + "x": 1.0}})
    with pytest.raises(ConfigError, match=rf"{section}\.nope"):
        cfg.replace(**{f"{section}.nope": 1})
