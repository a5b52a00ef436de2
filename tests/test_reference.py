"""The generated references and the config schema against what they describe: every config key of
every model, every command and option of the command line, the shipped JSON Schemas and the
yaml-language-server comments of the shipped configs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import typing
from pathlib import Path

import pytest
from conftest import simshear
from pydantic import BaseModel

from simshear import reference
from simshear.config import MODELS, read_yaml

ROOT = Path(__file__).resolve().parents[1]


def _model_keys(model: type[BaseModel], prefix: str = "") -> set[str]:
    """Every dotted key of a model, walked over pydantic's fields (not over the JSON Schema that the
    reference walks): a section's keys below it, `[]` for a list of sections."""
    keys: set[str] = set()
    for name, field in model.model_fields.items():
        key = prefix + name
        ann = field.annotation
        sub, suffix = None, ""
        for cand in (ann, *typing.get_args(ann)):
            origin = typing.get_origin(cand)
            if isinstance(cand, type) and issubclass(cand, BaseModel):
                sub = cand
            elif origin is list and typing.get_args(cand):
                item = typing.get_args(cand)[0]
                if isinstance(item, type) and issubclass(item, BaseModel):
                    sub, suffix = item, "[]"
        keys.add(key + suffix)
        if sub is not None:
            keys |= _model_keys(sub, key + suffix + ".")
    return keys


@pytest.mark.parametrize("scene", list(MODELS))
def test_the_config_reference_lists_every_key_of_the_model(scene):
    documented = [k.key for k in reference.config_keys(scene)]
    assert len(documented) == len(set(documented))
    assert set(documented) == _model_keys(MODELS[scene])
    text = reference.config_markdown(scene)
    for key in documented:
        assert f'id="{reference.key_anchor(scene, key)}"' in text and f"`{key}`" in text


def test_a_key_added_to_a_model_appears_in_the_reference():
    from pydantic import Field, create_model

    from simshear.config import Numerics, SimpleShearConfig

    extra = create_model(
        "NumericsPlus", __base__=Numerics, new_knob=(float, Field(0.5, gt=0, description="a knob [m]"))
    )
    model = create_model("Plus", __base__=SimpleShearConfig, numerics=(extra, extra()))
    MODELS["plus_test"] = model
    try:
        rows = {k.key: k for k in reference.config_keys("plus_test")}
    finally:
        del MODELS["plus_test"]
    row = rows["numerics.new_knob"]
    assert (row.default, row.unit, row.allowed, row.description) == ("0.5", "m", "> 0", "a knob")


def test_units_defaults_and_bounds_come_from_the_models():
    rows = {k.key: k for k in reference.config_keys("simple_shear")}
    assert (rows["material.kn"].unit, rows["material.kn"].default) == ("N/m per m of thickness", "1e8")
    assert rows["material.local_damping"].allowed == ">= 0, < 1"
    assert rows["specimen.preparation"].allowed.startswith("one of `oedometric`")
    assert rows["material.rolling"].type == "optional section" and rows["material.rolling.friction"].required
    parts = {k.key: k for k in reference.config_keys("particles")}
    assert parts["disks[]"].type == "list of sections" and parts["disks[].radius"].required


def test_the_cli_reference_lists_every_command_and_option():
    text = reference.cli_markdown()
    for name, cmd in reference.cli_commands():
        assert f"## `simshear {name}`" in text
        for p in cmd.params:
            if p.name == "help":
                continue
            names = getattr(p, "opts", [])
            if p.param_type_name == "argument":
                assert f"`{p.display_name_raw}`" in text, (name, p.name)
            else:
                assert all(f"`{o}`" in text for o in names), (name, names)
    assert "`vtp` \\| `xdmf` \\| `gsd`" in text  # --to of export is a choice


def test_export_choices_are_the_exporters_formats():
    from simshear.cli import ExportFormat
    from simshear.io.export import FORMATS

    assert typing.get_args(ExportFormat) == FORMATS


@pytest.mark.parametrize("scene", list(MODELS))
def test_the_shipped_schema_is_the_generated_one(scene):
    shipped = ROOT / "configs" / "schema" / f"{scene}.schema.json"
    assert shipped.read_text() == reference.schema_json(scene), (
        f"{shipped} is out of date: run `simshear schema -o configs/schema`"
    )


def test_every_shipped_config_names_its_schema_and_validates_against_it():
    jsonschema = pytest.importorskip("jsonschema", reason="the docs extra (make install)")
    for path in sorted((ROOT / "configs").glob("*.yaml")):
        first = path.read_text().splitlines()[0]
        data = read_yaml(path)
        assert first == f"# yaml-language-server: $schema=schema/{data['scene']}.schema.json", path
        schema = json.loads((ROOT / "configs" / "schema" / f"{data['scene']}.schema.json").read_text())
        jsonschema.validate(data, schema)
        bad = (
            {**data, "shear": {**data.get("shear", {}), "frictoin": 0.3}}
            if "shear" in data
            else {**data, "x": 1}
        )
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, schema)


def _cli(*args: str, cwd=ROOT) -> subprocess.CompletedProcess:
    return simshear(*args, cwd=cwd)  # in this process: the exit code and messages of the command line


def test_schema_command_prints_and_writes(tmp_path):
    r = _cli("schema", "biaxial")
    assert r.returncode == 0 and json.loads(r.stdout)["title"] == "simshear biaxial config"
    r = _cli("schema", "-o", str(tmp_path))
    assert r.returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{s}.schema.json" for s in MODELS)
    r = _cli("schema", "nope")
    assert r.returncode == 2 and "unknown" in r.stderr and "Traceback" not in r.stderr


def test_validate_takes_several_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scene: simple_shear\nshear: {frictoin: 0.3}\n")
    r = _cli("validate", "configs/tiny.yaml", "configs/biaxial.yaml")
    assert (
        r.returncode == 0 and "==> configs/tiny.yaml <==" in r.stdout and "2 of 2 configs valid" in r.stdout
    )
    r = _cli("validate", "configs/tiny.yaml", str(bad), "configs/biaxial.yaml")
    assert r.returncode == 2 and "2 of 3 configs valid" in r.stdout
    assert "frictoin" in r.stderr and "Traceback" not in r.stderr
    assert r.stdout.count("stage shear") == 1 and "stage compression" in r.stdout  # the third was checked


def test_shell_completion_is_offered():
    # the shell named (typer's switch for that): it would otherwise be detected from the parent
    # processes, which under make is sh, a shell typer has no completion for
    env = dict(os.environ, _TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION="1")
    r = subprocess.run([sys.executable, "-m", "simshear", "--show-completion", "bash"], capture_output=True,
                       text=True, cwd=ROOT, timeout=120, check=False, env=env)  # fmt: skip
    assert r.returncode == 0 and "_simshear_completion" in r.stdout, r.stderr
    r = _cli("--help")
    assert "--install-completion" in r.stdout
