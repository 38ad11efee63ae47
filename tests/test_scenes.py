"""Scenes: built-ins, TOML files, overrides, validation messages, the generated reference."""

import math
import re
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichi_mr import SceneError, Simulation, load_scene
from taichi_mr.scenes import docs
from taichi_mr.scenes.loader import LIBRARY, builtin_names, list_scenes, parse_override
from taichi_mr.scenes.schema import SCENE_KEYS, Scene

ROOT = Path(__file__).resolve().parents[1]
VALID = {"discretization": {"h": 0.1}, "time": {"end": 0.1},
         "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.3}]}}


def error_of(call, *args, **kwargs) -> str:
    with pytest.raises(SceneError) as info:
        call(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


def write(tmp_path, text, name="scene.toml") -> Path:
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


# -- built-in scenes -------------------------------------------------------------
def test_every_builtin_scene_loads_and_has_a_one_line_description():
    names = builtin_names()
    assert {"elliptical-vortex", "lamb-oseen", "perlman", "taylor-green"} <= set(names)
    for name, description in list_scenes():
        scene = load_scene(name)
        assert scene.name == name
        assert description == scene.get("description")
        assert description and "\n" not in description


def test_elliptical_vortex_is_the_koumoutsakos_case():
    scene = load_scene("elliptical-vortex")
    (vortex,) = scene.vortices
    assert vortex["kind"] == "elliptical" and vortex["profile"] == "mmz"
    assert vortex["semi_axes"] == [0.8, 1.6] and vortex["peak"] == 20.0
    assert scene.get("flow.viscosity") == 0.0 and scene.get("time.end") == 1.5
    # the settings that meet the benchmark's targets to t = 8 (docs/benchmarks)
    assert (scene.get("discretization.remesh_kernel"), scene.get("discretization.remesh_scheme"),
            scene.get("time.scheme"), scene.get("time.lagrangian_cfl")) == (
        "lambda64", "split", "rk2", 0.15)


@pytest.mark.parametrize("name, reynolds, finest, end", [
    ("cylinder-re3000", 3000, 256, 6.0), ("cylinder-re9500", 9500, 1024, 3.0)])
def test_the_fast_cylinders_are_koumoutsakos_and_leonards_cases(name, reynolds, finest, end):
    """D = 1 and U = 1 started impulsively, at the Reynolds number, finest spacing and
    final T = U t / R that docs/bodies.md gives, on nested levels."""
    scene = load_scene(name)
    (body,) = scene.bodies
    assert (body["radius"], body["velocity"], scene.get("flow.free_stream")) == (
        0.5, [0.0, 0.0], [1.0, 0.0])
    assert 1 / scene.get("flow.viscosity") == pytest.approx(reynolds, rel=1e-12)
    assert scene.get("multiresolution.mode") == "amr"
    levels = scene.get("multiresolution.levels")
    assert scene.get("discretization.h") / 2 ** (levels - 1) == pytest.approx(1 / finest)
    assert 2 * scene.get("time.end") == end


def test_taylor_green_is_a_viscous_periodic_box_of_two_pi():
    scene = load_scene("taylor-green")
    assert scene.get("domain.kind") == "periodic"
    assert scene.get("domain.size") == pytest.approx([2 * math.pi] * 2)
    assert scene.get("flow.viscosity") > 0


def test_a_path_loads_like_a_builtin(tmp_path):
    path = write(tmp_path, (LIBRARY / "perlman.toml").read_text(), "mine.toml")
    scene = load_scene(path)
    assert scene.name == "mine" and scene.data == load_scene("perlman").data
    assert load_scene(str(path)).data == scene.data


def test_a_resolved_scene_written_back_reloads_identically(tmp_path):
    scene = load_scene("elliptical-vortex")
    path = write(tmp_path, tomli_w.dumps(scene.data))
    assert load_scene(path).data == scene.data


# -- overrides ------------------------------------------------------------------
def test_overrides_set_dotted_keys_and_vortex_entries():
    scene = load_scene("elliptical-vortex", {"discretization.h": 0.05,
                                             "initial.vortex.0.peak": 10.0})
    assert scene.get("discretization.h") == 0.05
    assert scene.vortices[0]["peak"] == 10.0


def test_an_override_can_supply_a_required_key(tmp_path):
    path = write(tmp_path, '[[initial.vortex]]\nkind = "perlman"\n')
    assert "discretization.h is required" in error_of(load_scene, path)
    assert load_scene(path, {"discretization.h": 0.1}).get("discretization.h") == 0.1


@pytest.mark.parametrize("text, expected", [
    ("discretization.h=0.05", ("discretization.h", 0.05)),
    ("output.particles=true", ("output.particles", True)),
    ("domain.origin=[1, 2]", ("domain.origin", [1, 2])),
    ("time.scheme=rk4", ("time.scheme", "rk4")),
    ("description=1 2 3", ("description", "1 2 3")),
    ("description=42", ("description", "42")),
    ("initial.vortex.0.profile=quartic", ("initial.vortex.0.profile", "quartic")),
    ("time.end=soon", ("time.end", "soon")),
])
def test_parse_override_reads_toml_values_except_for_string_keys(text, expected):
    assert parse_override(text) == expected


def test_parse_override_needs_an_equals_sign():
    assert "key=value" in error_of(parse_override, "discretization.h")


# -- validation messages ------------------------------------------------------------
def test_unknown_key_is_named_with_a_suggestion():
    message = error_of(Scene.from_dict, VALID | {"time": {"ned": 1.0}})
    assert "unknown key 'time.ned'" in message and "Did you mean 'end'?" in message


def test_unknown_table_is_named_with_a_suggestion():
    message = error_of(Scene.from_dict, VALID | {"tiem": {"end": 1.0}})
    assert "'tiem'" in message and "Did you mean 'time'?" in message


def test_unknown_vortex_key_is_named_with_a_suggestion():
    vortex = {"kind": "lamb-oseen", "circulaton": 1.0}
    message = error_of(Scene.from_dict, VALID | {"initial": {"vortex": [vortex]}})
    assert "'circulaton'" in message and "Did you mean 'circulation'?" in message


def test_wrong_type_names_the_key_and_the_value():
    message = error_of(Scene.from_dict, VALID | {"discretization": {"h": "fine"}})
    assert message == "discretization.h must be a number, not 'fine'."


def test_missing_required_h_is_reported():
    message = error_of(Scene.from_dict, VALID | {"discretization": {}})
    assert message.startswith("discretization.h is required")


def test_out_of_range_names_the_bound():
    message = error_of(Scene.from_dict, VALID | {"discretization": {"h": -0.1}})
    assert message == "discretization.h must be > 0, not -0.1."
    message = error_of(Scene.from_dict, VALID | {"discretization": {"h": 0.1,
                                                                     "pse_core_ratio": 9}})
    assert "<= 4" in message


def test_bad_choice_suggests_the_closest():
    message = error_of(Scene.from_dict, VALID | {"time": {"scheme": "rk5"}})
    assert "must be one of 'rk2', 'rk3', 'rk4'" in message


def test_long_values_are_shortened_in_messages():
    message = error_of(Scene.from_dict, VALID | {"description": ["x" * 500]})
    assert len(message) < 150


def test_errors_from_a_file_name_the_file(tmp_path):
    path = write(tmp_path, tomli_w.dumps(VALID | {"time": {"end": -1.0}}))
    assert error_of(load_scene, path).startswith(f"{path}: time.end must be >= 0")


def test_unknown_scene_name_lists_the_builtins_with_a_suggestion():
    message = error_of(load_scene, "ellipse")
    assert "Did you mean 'elliptical-vortex'?" in message
    assert all(name in message for name in builtin_names())


def test_missing_file_is_one_sentence(tmp_path):
    assert "does not exist" in error_of(load_scene, tmp_path / "none.toml")


def test_toml_syntax_error_names_file_and_line(tmp_path):
    path = write(tmp_path, "[time]\nend = 1.0\nh = = 2\n")
    message = error_of(load_scene, path)
    assert str(path) in message and "line 3" in message


def test_undecodable_bytes_name_the_line(tmp_path):
    path = write(tmp_path, b"[time]\nend = 1.0\n\xff\xfe\n")
    message = error_of(load_scene, path)
    assert "not UTF-8" in message and "line 3" in message


def test_a_folder_named_like_a_builtin_does_not_hide_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "perlman").mkdir()
    assert load_scene("perlman").name == "perlman"


def test_a_folder_is_not_a_scene(tmp_path):
    assert "cannot read" in error_of(load_scene, tmp_path)


# -- property: no mutation of a valid file gives a traceback -----------------------
BASE = tomllib.loads((LIBRARY / "elliptical-vortex.toml").read_text())
KEYS = [k.path for k in SCENE_KEYS] + ["initial.vortex.0.kind", "initial.vortex.0.peak",
                                       "initial.vortex.0.semi_axes", "initial.vortex"]
toml_scalars = st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1), st.floats(),
                         st.text(max_size=20), st.datetimes(), st.dates())
toml_values = st.recursive(toml_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=6)
paths = st.one_of(st.sampled_from(KEYS), st.lists(st.text(min_size=1, max_size=8),
                                                  min_size=1, max_size=3).map(".".join))


def _mutate(data, mutation):
    kind, path, value = mutation
    parts = path.split(".")
    node = data
    for part in parts[:-1]:
        node = node.get(part) if isinstance(node, dict) else (
            node[0] if isinstance(node, list) and node else None)
        if not isinstance(node, (dict, list)):
            return
    if isinstance(node, list):
        node = node[0] if node and isinstance(node[0], dict) else None
        if node is None:
            return
    if kind == "delete":
        node.pop(parts[-1], None)
    else:
        node[parts[-1]] = value


mutations = st.tuples(st.sampled_from(["set", "delete"]), paths, toml_values)
garbage = st.tuples(st.integers(0, 2000), st.binary(min_size=1, max_size=40))


@settings(max_examples=250, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(changes=st.lists(mutations, max_size=4), noise=st.none() | garbage)
def test_mutated_scene_files_give_a_scene_or_a_one_line_error(tmp_path, changes, noise):
    data = tomllib.loads(tomli_w.dumps(BASE))
    for change in changes:
        _mutate(data, change)
    raw = tomli_w.dumps(data).encode()
    if noise is not None:
        at, junk = noise
        raw = raw[:at] + junk + raw[at:]
    path = write(tmp_path, raw)
    try:
        scene = load_scene(path)
    except SceneError as err:
        assert str(err) and "\n" not in str(err)
    else:
        assert Scene.from_dict(scene.data).data == scene.data
        assert scene.get("discretization.h") > 0


# -- the generated reference ------------------------------------------------------
def test_docs_scenes_md_is_generated_from_the_schema():
    committed = (ROOT / "docs" / "scenes.md").read_text()
    assert committed == docs.render(), \
        "regenerate it: python -m taichi_mr.scenes.docs > docs/scenes.md"
    for key in SCENE_KEYS:
        assert f"`{key.path}`" in committed


def test_a_uniform_level_refuses_the_solvers_of_other_modes():
    for name in ("schwarz", "fmm"):
        with pytest.raises(SceneError, match=f"velocity.solver '{name}' is not a solver of a "
                                             "uniform level"):
            Simulation(load_scene("perlman", {"velocity.solver": name}))


# -- a scene holds only the keys it reads ---------------------------------------------
# What a uniform, inviscid, unbounded scene reads, listed by hand from the models.
PERLMAN_KEYS = {
    "description", "time.end", "time.lagrangian_cfl", "time.scheme", "flow.equation",
    "flow.viscosity", "domain.kind", "domain.origin", "domain.capacity", "discretization.h",
    "discretization.remesh_kernel", "discretization.remesh_scheme", "discretization.block",
    "discretization.support_threshold", "multiresolution.mode", "velocity.solver",
    "output.diagnostics_every", "output.energy_every", "output.check_every",
    "output.fields_every", "output.checkpoint_every", "output.particles", "backend.arch",
    "backend.precision", "initial.vortex"}


def dotted_keys(table: dict, prefix: str = "") -> set:
    """The dotted paths of the leaves of a nested table (lists are leaves)."""
    keys = set()
    for name, value in table.items():
        path = f"{prefix}{name}"
        keys |= dotted_keys(value, path + ".") if isinstance(value, dict) else {path}
    return keys


def test_keys_a_mode_does_not_read_are_refused_naming_the_mode_that_does():
    for name, key, value, reader in [
            ("perlman", "multiresolution.levels", 3, "multiresolution.mode 'amr'"),
            ("perlman", "multiresolution.map.kind", "polar", "multiresolution.mode 'mapped'"),
            ("perlman", "discretization.pse_kernel", "gaussian4", "flow.viscosity > 0"),
            ("perlman", "velocity.schwarz_overlap", 32, "multiresolution.mode 'amr'"),
            ("lamb-oseen-mapped", "time.scheme", "rk3",
             "multiresolution.mode 'uniform' or 'amr'"),
            ("taylor-green", "domain.capacity", 512, "domain.kind 'unbounded'")]:
        with pytest.raises(SceneError, match=rf"^{re.escape(name)}: {re.escape(key)} is read "
                                             rf"only with {re.escape(reader)}, and this "
                                             "scene has "):
            load_scene(name, {key: value})


def test_switching_the_mode_by_an_override_names_the_keys_left_out_once(capsys):
    scene = load_scene("elliptical-vortex-amr", {"multiresolution.mode": "uniform"})
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("note: "), err
    for key in ("multiresolution.levels", "multiresolution.buffer"):
        assert key in err and scene.get(key) is None
    assert scene.get("multiresolution.mode") == "uniform"
    assert scene.get("discretization.h") == 0.04


def test_a_uniform_inviscid_unbounded_scene_holds_no_key_of_another_mode():
    written = tomli_w.dumps(load_scene("perlman").data)
    assert dotted_keys(tomllib.loads(written)) == PERLMAN_KEYS
