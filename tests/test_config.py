"""The TOML robot configuration: bad input is rejected with a `ConfigError` that names
the source, the field and the offending value; good input builds the model it says.

Each rejection test starts from the parsed prototype (`data/prototype.toml`), breaks
one thing in a deep copy and feeds it to `config_from_dict`.
"""

import copy
import math
import re
import tomllib

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxhex  # noqa: E402

SOURCE = "x.toml"

# The fuzzy alternative given (commented out) in data/prototype.toml.
FUZZY = {
    "kind": "fuzzy",
    "C_m": 0.6e6,
    "C_a": 1.5e6,
    "dC_m": 0.1e6,
    "dC_a": 0.2e6,
    "A_1": 2.0e-6,
    "A_2": 8.0e-6,
}


@pytest.fixture(scope="module")
def proto_dict() -> dict:
    with open(jaxhex.prototype_path(), "rb") as f:
        return tomllib.load(f)


def edited(base: dict, path: tuple[str, ...], value) -> dict:
    """A deep copy of `base` with the entry at `path` set to `value`."""
    d = copy.deepcopy(base)
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


def deleted(base: dict, path: tuple[str, ...]) -> dict:
    d = copy.deepcopy(base)
    node = d
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return d


def all_of(*fragments: str) -> str:
    """A regex that matches a message containing every fragment (in any order)."""
    return "(?s)" + "".join(f"(?=.*{re.escape(f)})" for f in fragments)


def assert_rejected(d: dict, *fragments: str) -> str:
    """`config_from_dict(d)` raises a ConfigError naming the source and each fragment."""
    with pytest.raises(jaxhex.ConfigError, match=all_of(SOURCE, *fragments)) as info:
        jaxhex.config_from_dict(d, source=SOURCE)
    return str(info.value)


def field(path: tuple[str, ...], value) -> str:
    """How the loader names a field and its value: `[table] key = value`."""
    return f"[{'.'.join(path[:-1])}] {path[-1]} = {value!r}"


# --------------------------------------------------------------------------------------
# Missing and unknown keys
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "path",
    [
        ("platform", "mass"),
        ("platform", "inertia"),
        ("geometry", "height"),
        ("rods", "density"),
        ("rods", "modal_damping"),
        ("rods", "stiffness"),
        ("rods", "stiffness", "C"),
        ("model", "n_modes"),
    ],
    ids=lambda p: ".".join(p),
)
def test_missing_key(proto_dict, path):
    table = ".".join(path[:-1])
    assert_rejected(deleted(proto_dict, path), f"[{table}]", "missing", repr(path[-1]))


@pytest.mark.parametrize("table", ["model", "geometry", "platform", "rods"])
def test_missing_table(proto_dict, table):
    assert_rejected(deleted(proto_dict, (table,)), "missing", repr(table))


@pytest.mark.parametrize(
    "path, value",
    [
        (("rods", "colour"), "red"),
        (("sensors",), {"range": 2e-3}),
        (("model", "solver"), "tsit5"),
        (("platform", "weight"), 15.0),
        (("geometry", "edge"), 0.5),  # an octahedron key in a six_six table
        (("rods", "stiffness", "C_m"), 1e6),  # a fuzzy key in a linear table
    ],
    ids=lambda x: ".".join(x) if isinstance(x, tuple) else None,
)
def test_unknown_key(proto_dict, path, value):
    table = ".".join(path[:-1])
    assert_rejected(edited(proto_dict, path, value), f"[{table}]", "unknown", repr(path[-1]))


# --------------------------------------------------------------------------------------
# Bad scalar values: non-positive, wrong type, not finite
# --------------------------------------------------------------------------------------

NAN, INF = float("nan"), float("inf")

BAD_SCALARS = [
    # non-positive masses
    (("platform", "mass"), 0),
    (("platform", "mass"), -1),
    (("platform", "mass"), -1.0),
    (("rods", "joint_mass"), 0),
    (("rods", "joint_mass"), -0.25),
    # lengths / geometry
    (("geometry", "height"), 0),
    (("geometry", "height"), -0.4),
    (("geometry", "base_radius"), -0.1),
    (("geometry", "platform_radius"), 0.0),
    (("geometry", "base_gap_deg"), -20.0),
    (("geometry", "base_stretch"), [1.12, 0.0]),
    # areas, densities, stiffnesses
    (("rods", "area"), 0),
    (("rods", "area"), -3e-4),
    (("rods", "density"), 0),
    (("rods", "density"), -7850.0),
    (("rods", "hinge_stiffness"), 0),
    (("rods", "hinge_stiffness"), -3e6),
    (("rods", "stiffness", "C"), 0),
    (("rods", "stiffness", "C"), -1e6),
    # dampings may be zero but not negative
    (("rods", "hinge_damping"), -150.0),
    (("rods", "drive_damping"), -1),
    # a string / a bool where a number is expected
    (("platform", "mass"), "15.0"),
    (("rods", "area"), "3e-4"),
    (("geometry", "height"), True),
    (("rods", "stiffness", "C"), None),
    # not finite
    (("platform", "mass"), NAN),
    (("platform", "mass"), INF),
    (("rods", "density"), NAN),
    (("geometry", "height"), -INF),
    (("rods", "hinge_damping"), NAN),
    (("rods", "stiffness", "C"), INF),
]


def _bad_value_fragment(path, value):
    # `base_stretch` is checked entry by entry: the message names the bad entry.
    if path[-1] == "base_stretch":
        return field(path, 0.0)
    return field(path, value)


@pytest.mark.parametrize(
    "path, value",
    BAD_SCALARS,
    ids=[f"{'.'.join(p)}={v!r}" for p, v in BAD_SCALARS],
)
def test_bad_value(proto_dict, path, value):
    assert_rejected(edited(proto_dict, path, value), _bad_value_fragment(path, value))


def test_bad_value_messages_say_what_is_wrong(proto_dict):
    assert_rejected(edited(proto_dict, ("platform", "mass"), 0), "must be > 0")
    assert_rejected(edited(proto_dict, ("platform", "mass"), "15"), "must be a number")
    assert_rejected(edited(proto_dict, ("platform", "mass"), NAN), "must be finite")
    assert_rejected(edited(proto_dict, ("rods", "drive_damping"), -1.0), "must be >= 0")


@pytest.mark.parametrize("path", [("rods", "hinge_damping"), ("rods", "drive_damping")])
def test_zero_damping_is_allowed(proto_dict, path):
    model = jaxhex.config_from_dict(edited(proto_dict, path, 0.0), source=SOURCE)
    np.testing.assert_array_equal(np.asarray(getattr(model.rods, path[-1])), np.zeros(6))


def test_huge_integer_is_a_config_error(proto_dict):
    # tomllib parses `mass = 1000…0` (401 digits) to a Python int; float() of it
    # overflows. The loader must still answer with a ConfigError naming the field.
    huge = 10**400
    assert_rejected(edited(proto_dict, ("platform", "mass"), huge), "[platform] mass")


# --------------------------------------------------------------------------------------
# Per-rod lists
# --------------------------------------------------------------------------------------


def test_per_rod_list_with_one_negative_entry(proto_dict):
    c = [1e6, 1e6, 1e6, -2e5, 1e6, 1e6]
    assert_rejected(
        edited(proto_dict, ("rods", "stiffness", "C"), c),
        field(("rods", "stiffness", "C"), -2e5),
        "must be > 0",
    )


@pytest.mark.parametrize("key", ["density", "area", "joint_mass", "hinge_stiffness"])
def test_per_rod_list_with_one_zero_entry(proto_dict, key):
    values = [1.0, 2.0, 3.0, 4.0, 0.0, 6.0]
    assert_rejected(edited(proto_dict, ("rods", key), values), field(("rods", key), 0.0))


def test_per_rod_list_with_a_nan_entry(proto_dict):
    values = [3e-4, 3e-4, NAN, 3e-4, 3e-4, 3e-4]
    assert_rejected(
        edited(proto_dict, ("rods", "area"), values), field(("rods", "area"), NAN), "finite"
    )


@pytest.mark.parametrize("n", [0, 1, 5, 7])
@pytest.mark.parametrize("path", [("rods", "area"), ("rods", "stiffness", "C")])
def test_per_rod_list_of_wrong_length(proto_dict, path, n):
    values = [1.0 + k for k in range(n)]
    if n == 1:
        # A one-element list is not the documented scalar form either.
        values = [2.0]
    assert_rejected(edited(proto_dict, path, values), field(path, values), f"got {n}")


# --------------------------------------------------------------------------------------
# Platform inertia
# --------------------------------------------------------------------------------------

INERTIA = [
    [0.12864, 0.00576, 0.01440],
    [0.00576, 0.13344, -0.00960],
    [0.01440, -0.00960, 0.21008],
]


def test_non_symmetric_inertia(proto_dict):
    bad = copy.deepcopy(INERTIA)
    bad[0][1] = 0.006  # I_xy != I_yx
    assert_rejected(
        edited(proto_dict, ("platform", "inertia"), bad),
        field(("platform", "inertia"), bad),
        "symmetric",
    )


@pytest.mark.parametrize(
    "inertia",
    [
        [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, -0.05]],  # a negative eigenvalue
        [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.0]],  # singular
        [[0.1, 0.2, 0.0], [0.2, 0.1, 0.0], [0.0, 0.0, 0.1]],  # positive diagonal, eig −0.1
        [[-0.1, 0.0, 0.0], [0.0, -0.1, 0.0], [0.0, 0.0, -0.1]],  # negative definite
    ],
    ids=["negative-eigenvalue", "singular", "indefinite-positive-diagonal", "negative"],
)
def test_inertia_not_positive_definite(proto_dict, inertia):
    assert np.allclose(inertia, np.transpose(inertia))
    assert np.linalg.eigvalsh(inertia)[0] <= 0
    assert_rejected(
        edited(proto_dict, ("platform", "inertia"), inertia),
        field(("platform", "inertia"), inertia),
        "positive definite",
    )


@pytest.mark.parametrize(
    "inertia",
    [
        [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0]],  # 2×3
        [0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.1],  # flat 9
        [0.1, 0.1, 0.1],  # a diagonal is not a tensor
        0.1,
        [[0.1, 0.0, 0.0], [0.0, 0.1], [0.0, 0.0, 0.1]],  # ragged
        [["a", 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]],  # not numbers
    ],
    ids=["2x3", "flat9", "diagonal", "scalar", "ragged", "string"],
)
def test_inertia_of_wrong_shape(proto_dict, inertia):
    assert_rejected(
        edited(proto_dict, ("platform", "inertia"), inertia),
        field(("platform", "inertia"), inertia),
    )


def test_inertia_with_nan(proto_dict):
    bad = copy.deepcopy(INERTIA)
    bad[2][2] = NAN
    assert_rejected(
        edited(proto_dict, ("platform", "inertia"), bad),
        field(("platform", "inertia"), bad),
        "finite",
    )


# --------------------------------------------------------------------------------------
# Modal damping ξ_i in [0, 1)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "xi",
    [1.0, -0.1, 1.5, [0.01, 0.01, 1.0, 0.01], [0.01, -1e-3, 0.01, 0.01]],
    ids=["1.0", "-0.1", "1.5", "list-with-1", "list-with-negative"],
)
def test_modal_damping_outside_unit_interval(proto_dict, xi):
    assert_rejected(
        edited(proto_dict, ("rods", "modal_damping"), xi),
        field(("rods", "modal_damping"), xi),
        "[0, 1)",
    )


@pytest.mark.parametrize("n", [1, 3, 5])
def test_modal_damping_list_length_differs_from_n_modes(proto_dict, n):
    assert proto_dict["model"]["n_modes"] == 4
    xi = [0.005] * n
    assert_rejected(
        edited(proto_dict, ("rods", "modal_damping"), xi),
        field(("rods", "modal_damping"), xi),
        "n_modes = 4",
    )


@pytest.mark.parametrize("xi", [NAN, "0.01", [0.01, 0.01, "x", 0.01]], ids=repr)
def test_modal_damping_not_a_number(proto_dict, xi):
    bad = "x" if isinstance(xi, list) else xi
    assert_rejected(
        edited(proto_dict, ("rods", "modal_damping"), xi), field(("rods", "modal_damping"), bad)
    )


def test_modal_damping_zero_is_allowed(proto_dict):
    model = jaxhex.config_from_dict(edited(proto_dict, ("rods", "modal_damping"), 0.0))
    np.testing.assert_array_equal(np.asarray(model.rods.modal_damping), np.zeros((6, 4)))


# --------------------------------------------------------------------------------------
# Fuzzy stiffness
# --------------------------------------------------------------------------------------


def fuzzy_dict(proto_dict, **changes) -> dict:
    return edited(proto_dict, ("rods", "stiffness"), {**FUZZY, **changes})


@pytest.mark.parametrize(
    "changes, key, value",
    [
        ({"A_1": 8.0e-6}, "A_1", 8.0e-6),  # A_1 = A_2
        ({"A_1": 1.0e-5}, "A_1", 1.0e-5),  # A_1 > A_2
        ({"A_1": 9.0e-6, "A_2": 3.0e-6}, "A_1", 9.0e-6),  # reversed
        ({"dC_m": 0.6e6}, "dC_m", 0.6e6),  # dC_m = C_m
        ({"dC_m": 0.9e6}, "dC_m", 0.9e6),  # dC_m > C_m
        ({"dC_a": 1.5e6}, "dC_a", 1.5e6),  # dC_a = C_a
        ({"C_m": 0.0}, "C_m", 0.0),
        ({"C_a": -1.5e6}, "C_a", -1.5e6),
        ({"dC_m": -1.0}, "dC_m", -1.0),
        ({"A_1": -1e-6}, "A_1", -1e-6),
        ({"A_2": 0.0}, "A_2", 0.0),
        ({"smooth": "yes"}, "smooth", "yes"),
    ],
    ids=[
        "A1=A2",
        "A1>A2",
        "reversed",
        "dCm=Cm",
        "dCm>Cm",
        "dCa=Ca",
        "Cm=0",
        "Ca<0",
        "dCm<0",
        "A1<0",
        "A2=0",
        "smooth-string",
    ],
)
def test_bad_fuzzy_stiffness(proto_dict, changes, key, value):
    assert_rejected(fuzzy_dict(proto_dict, **changes), field(("rods", "stiffness", key), value))


def test_fuzzy_breakpoints_message_names_both(proto_dict):
    msg = assert_rejected(fuzzy_dict(proto_dict, A_1=1.0e-5), "A_1 = 1e-05")
    assert "A_2 = 8e-06" in msg


def test_fuzzy_per_rod_breakpoints_checked_per_rod(proto_dict):
    a1 = [2e-6, 2e-6, 2e-6, 2e-6, 2e-6, 9e-6]  # only rod 6 has A_1 > A_2
    assert_rejected(fuzzy_dict(proto_dict, A_1=a1), field(("rods", "stiffness", "A_1"), a1))


def test_unknown_fuzzy_key(proto_dict):
    assert_rejected(fuzzy_dict(proto_dict, C_x=1e6), "[rods.stiffness]", "unknown", repr("C_x"))


@pytest.mark.parametrize("key", ["C_m", "C_a", "dC_m", "dC_a", "A_1", "A_2"])
def test_missing_fuzzy_key(proto_dict, key):
    spec = {k: v for k, v in FUZZY.items() if k != key}
    assert_rejected(
        edited(proto_dict, ("rods", "stiffness"), spec), "[rods.stiffness]", "missing", repr(key)
    )


@pytest.mark.parametrize("kind", ["bilinear", None, 3])
def test_unknown_stiffness_kind(proto_dict, kind):
    spec = {**FUZZY, "kind": kind}
    if kind is None:
        del spec["kind"]
    assert_rejected(
        edited(proto_dict, ("rods", "stiffness"), spec), field(("rods", "stiffness", "kind"), kind)
    )


# --------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------

ANGLES = np.deg2rad([10.0, 50.0, 130.0, 170.0, 250.0, 290.0])


def radial_layout(base_radius=0.25, platform_radius=0.15, height=0.40) -> dict:
    """Each base joint radially outward of its platform joint: every rod lies in a
    plane through the vertical axis, so no rod resists a twist about z."""
    return {
        "kind": "joints",
        "base_joints": [[base_radius * np.cos(t), base_radius * np.sin(t), 0.0] for t in ANGLES],
        "platform_joints": [
            [platform_radius * np.cos(t), platform_radius * np.sin(t), 0.0] for t in ANGLES
        ],
        "pole": [0.0, 0.0, height],
    }


@pytest.mark.parametrize(
    "layout",
    [radial_layout(), radial_layout(0.15, 0.25), radial_layout(0.2, 0.2)],
    ids=["outward", "inward", "vertical"],
)
def test_degenerate_geometry_is_rejected(proto_dict, layout):
    msg = assert_rejected(edited(proto_dict, ("geometry",), layout), "[geometry]")
    assert re.search("singular|degenerate", msg), msg


def test_coincident_joints_are_rejected(proto_dict):
    layout = radial_layout()
    layout["pole"] = [0.0, 0.0, 0.0]
    layout["platform_joints"] = layout["base_joints"]  # zero-length rods
    assert_rejected(edited(proto_dict, ("geometry",), layout), "[geometry]", "rod lengths")


@pytest.mark.parametrize("kind", ["triangle", None, "Six_Six"])
def test_unknown_geometry_kind(proto_dict, kind):
    geometry = dict(proto_dict["geometry"], kind=kind)
    if kind is None:
        del geometry["kind"]
    assert_rejected(edited(proto_dict, ("geometry",), geometry), field(("geometry", "kind"), kind))


@pytest.mark.parametrize(
    "key, value",
    [
        ("base_joints", [[0.0, 0.0, 0.0]] * 5),
        ("platform_joints", [[0.0, 0.0]] * 6),
        ("pole", [0.0, 0.4]),
        ("pole", [0.0, 0.0, NAN]),
    ],
    ids=["base5", "platform6x2", "pole2", "pole-nan"],
)
def test_bad_joint_arrays(proto_dict, key, value):
    layout = radial_layout()
    layout[key] = value
    assert_rejected(edited(proto_dict, ("geometry",), layout), field(("geometry", key), value))


@pytest.mark.parametrize("edge", [0.0, -0.5, "0.5"])
def test_bad_octahedron_edge(proto_dict, edge):
    d = edited(proto_dict, ("geometry",), {"kind": "octahedron", "edge": edge})
    assert_rejected(d, field(("geometry", "edge"), edge))


# --------------------------------------------------------------------------------------
# [model]
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "key, value",
    [
        ("n_modes", 0),
        ("n_modes", -2),
        ("n_modes", 2.5),
        ("n_modes", 4.0),
        ("n_modes", "4"),
        ("n_modes", True),
        ("kinematics", "exact"),
        ("kinematics", "Linear"),
        ("variant", "paper"),
        ("variant", None),
    ],
    ids=lambda x: repr(x),
)
def test_bad_model_table(proto_dict, key, value):
    assert_rejected(edited(proto_dict, ("model", key), value), field(("model", key), value))


# --------------------------------------------------------------------------------------
# load_config on files
# --------------------------------------------------------------------------------------


def test_load_config_missing_file(tmp_path):
    path = tmp_path / "no_such_robot.toml"
    with pytest.raises(FileNotFoundError, match=re.escape(str(path))):
        jaxhex.load_config(path)


def test_load_config_broken_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(jaxhex.prototype_path().read_text() + "\n[rods\nmass = \n", encoding="utf-8")
    with pytest.raises(jaxhex.ConfigError, match=all_of(str(path), "TOML")):
        jaxhex.load_config(path)


def test_load_config_names_the_file_on_bad_values(tmp_path):
    text = jaxhex.prototype_path().read_text(encoding="utf-8")
    assert "mass = 15.0" in text
    path = tmp_path / "light.toml"
    path.write_text(text.replace("mass = 15.0", "mass = -15.0", 1), encoding="utf-8")
    with pytest.raises(jaxhex.ConfigError, match=all_of(str(path), "[platform] mass = -15.0")):
        jaxhex.load_config(path)


def test_load_config_accepts_str_path(tmp_path):
    path = tmp_path / "copy.toml"
    path.write_text(jaxhex.prototype_path().read_text(encoding="utf-8"), encoding="utf-8")
    model = jaxhex.load_config(str(path))
    assert model.n_modes == 4


def test_config_error_is_a_value_error():
    assert issubclass(jaxhex.ConfigError, ValueError)


# --------------------------------------------------------------------------------------
# Good configurations
# --------------------------------------------------------------------------------------


def test_prototype_loads(prototype, proto_dict):
    assert isinstance(prototype, jaxhex.Hexapod)
    assert prototype.n_modes == 4
    assert prototype.kinematics == "linear"
    assert isinstance(prototype.variant, jaxhex.ConsistentRodModel)
    assert prototype.variant.name == "consistent"
    assert float(prototype.platform.mass) == 15.0
    np.testing.assert_array_equal(np.asarray(prototype.platform.inertia), np.array(INERTIA))
    rods = prototype.rods
    for key, value in [
        ("density", 7850.0),
        ("area", 3.0e-4),
        ("joint_mass", 0.25),
        ("hinge_stiffness", 3.0e6),
        ("hinge_damping", 150.0),
        ("drive_damping", 500.0),
    ]:
        np.testing.assert_array_equal(np.asarray(getattr(rods, key)), np.full(6, value))
    np.testing.assert_array_equal(np.asarray(rods.modal_damping), np.full((6, 4), 0.005))
    assert isinstance(rods.stiffness, jaxhex.LinearStiffness)
    np.testing.assert_array_equal(np.asarray(rods.stiffness.C), np.full(6, 1.0e6))
    lengths = np.asarray(prototype.rod_lengths)
    assert np.all((lengths > 0.425) & (lengths < 0.446)), lengths  # 0.43–0.45 m, as documented

    # config_from_dict on the parsed file gives the same model as load_prototype.
    again = jaxhex.config_from_dict(proto_dict, source=SOURCE)
    np.testing.assert_array_equal(np.asarray(again.rod_lengths), lengths)


def test_prototype_matches_six_six_layout(prototype, proto_dict):
    g = proto_dict["geometry"]
    expected = jaxhex.six_six_layout(
        g["base_radius"],
        g["platform_radius"],
        g["height"],
        math.radians(g["base_gap_deg"]),
        math.radians(g["platform_gap_deg"]),
        base_stretch=tuple(g["base_stretch"]),
    )
    np.testing.assert_array_equal(
        np.asarray(prototype.geometry.base_joints), np.asarray(expected.base_joints)
    )
    np.testing.assert_array_equal(np.asarray(prototype.geometry.pole), [0.0, 0.0, g["height"]])


def test_base_stretch_is_optional(proto_dict):
    model = jaxhex.config_from_dict(deleted(proto_dict, ("geometry", "base_stretch")))
    a = np.asarray(model.geometry.base_joints)
    np.testing.assert_allclose(np.hypot(a[:, 0], a[:, 1]), 0.25, rtol=1e-14)


def test_joints_config_reproduces_prototype(prototype, proto_dict):
    geometry = prototype.geometry
    layout = {
        "kind": "joints",
        "base_joints": np.asarray(geometry.base_joints).tolist(),
        "platform_joints": np.asarray(geometry.platform_joints).tolist(),
        "pole": np.asarray(geometry.pole).tolist(),
    }
    model = jaxhex.config_from_dict(edited(proto_dict, ("geometry",), layout), source=SOURCE)
    np.testing.assert_allclose(
        np.asarray(model.rod_lengths), np.asarray(prototype.rod_lengths), rtol=1e-15
    )
    np.testing.assert_allclose(
        np.asarray(model.geometry.axes), np.asarray(geometry.axes), rtol=0, atol=1e-15
    )


@pytest.mark.parametrize("edge", [0.5, 1.0])
def test_octahedron_config(proto_dict, edge):
    d = edited(proto_dict, ("geometry",), {"kind": "octahedron", "edge": edge})
    model = jaxhex.config_from_dict(d, source=SOURCE)
    np.testing.assert_allclose(np.asarray(model.rod_lengths), np.full(6, edge), rtol=1e-14)


@pytest.mark.parametrize("smooth", [None, False, True])
def test_fuzzy_config(proto_dict, smooth):
    extra = {} if smooth is None else {"smooth": smooth}
    model = jaxhex.config_from_dict(fuzzy_dict(proto_dict, **extra), source=SOURCE)
    law = model.rods.stiffness
    assert isinstance(law, jaxhex.FuzzyStiffness)
    assert law.smooth is bool(smooth)
    np.testing.assert_allclose(np.asarray(law.secant(np.zeros(6))), FUZZY["C_m"], rtol=1e-15)
    np.testing.assert_allclose(np.asarray(law.secant(np.full(6, 1e-3))), FUZZY["C_a"], rtol=1e-15)
    # Halfway between the breakpoints both ramps give the mean.
    mid = 0.5 * (FUZZY["A_1"] + FUZZY["A_2"])
    np.testing.assert_allclose(
        np.asarray(law.secant(np.full(6, mid))), 0.5 * (FUZZY["C_m"] + FUZZY["C_a"]), rtol=1e-12
    )
    np.testing.assert_array_equal(np.asarray(law.dC_m), np.full(6, FUZZY["dC_m"]))
    np.testing.assert_array_equal(np.asarray(law.A_2), np.full(6, FUZZY["A_2"]))


def test_per_rod_lists_are_honoured(proto_dict):
    d = copy.deepcopy(proto_dict)
    d["rods"]["area"] = [1e-4, 2e-4, 3e-4, 4e-4, 5e-4, 6e-4]
    d["rods"]["density"] = [7850.0, 7850.0, 2700.0, 7850.0, 7850.0, 7850.0]
    d["rods"]["joint_mass"] = [0.25, 0.25, 0.5, 0.25, 0.25, 0.25]
    d["rods"]["drive_damping"] = [500.0, 500.0, 0.0, 500.0, 500.0, 500.0]
    d["rods"]["stiffness"]["C"] = [1e6, 1e6, 3e6, 1e6, 1e6, 1e6]
    model = jaxhex.config_from_dict(d, source=SOURCE)
    rods = model.rods
    np.testing.assert_array_equal(np.asarray(rods.area), d["rods"]["area"])
    assert float(rods.area[2]) == 3e-4  # rod 3 is index 2
    assert float(rods.density[2]) == 2700.0
    assert float(rods.joint_mass[2]) == 0.5
    assert float(rods.drive_damping[2]) == 0.0
    assert float(rods.stiffness.C[2]) == 3e6
    others = [0, 1, 3, 4, 5]
    np.testing.assert_array_equal(np.asarray(rods.stiffness.C)[others], 1e6)
    np.testing.assert_array_equal(np.asarray(rods.density)[others], 7850.0)


def test_fuzzy_per_rod_lists_are_honoured(proto_dict):
    c_m = [0.6e6, 0.6e6, 0.7e6, 0.6e6, 0.6e6, 0.6e6]
    model = jaxhex.config_from_dict(fuzzy_dict(proto_dict, C_m=c_m), source=SOURCE)
    secant = np.asarray(model.rods.stiffness.secant(np.zeros(6)))
    np.testing.assert_array_equal(secant, c_m)


def test_modal_damping_list_is_honoured(proto_dict):
    xi = [0.01, 0.005, 0.002, 0.001]
    model = jaxhex.config_from_dict(edited(proto_dict, ("rods", "modal_damping"), xi))
    np.testing.assert_array_equal(np.asarray(model.rods.modal_damping), np.tile(xi, (6, 1)))


@pytest.mark.parametrize("n_modes", [1, 2, 7])
def test_n_modes_is_honoured(proto_dict, n_modes):
    model = jaxhex.config_from_dict(edited(proto_dict, ("model", "n_modes"), n_modes))
    assert model.n_modes == n_modes
    assert model.rods.modal_damping.shape == (6, n_modes)


@pytest.mark.parametrize(
    "key, value, default",
    [("kinematics", "finite", "linear"), ("variant", "printed", "consistent")],
)
def test_model_options(proto_dict, key, value, default):
    def option(model):  # the rod model is an object; its configuration name says which
        got = getattr(model, key)
        return got if isinstance(got, str) else got.name

    model = jaxhex.config_from_dict(edited(proto_dict, ("model", key), value))
    assert option(model) == value
    model = jaxhex.config_from_dict(deleted(proto_dict, ("model", key)))
    assert option(model) == default


def test_integers_are_accepted_for_floats(proto_dict):
    model = jaxhex.config_from_dict(edited(proto_dict, ("platform", "mass"), 15))
    assert float(model.platform.mass) == 15.0
