"""The scenario file documented from one source: ``seasar scenario --describe`` covers every key of every
bundled scenario, with help and (for a number) a unit, and its JSON Schema accepts every bundled scenario
and refuses a misspelt key."""

from __future__ import annotations

import dataclasses
import json
import tomllib
import typing
from pathlib import Path
from typing import Any

import pytest

from seasar.cli import main
from seasar.sitl.configlib import ConfigError, describe, from_dict, is_numeric, json_schema
from seasar.sitl.sar import SARCase
from seasar.sitl.scenario import Scenario, bundled_scenarios, load_scenario, scenario_path

BUNDLED = bundled_scenarios()


def _toml(name: str) -> dict[str, Any]:
    return tomllib.loads(scenario_path(name).read_text(encoding="utf-8"))


def _keys(table: dict[str, Any], prefix: str = "") -> set[str]:
    """The dotted keys of a parsed TOML file (an array of tables' keys under the array's name)."""
    out = set()
    for k, v in table.items():
        full = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out |= _keys(v, full)
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for x in v:
                out |= _keys(x, full)
        else:
            out.add(full)
    return out


def _described() -> dict[str, Any]:
    """Every described key, and each key a file may give the same number by in another unit (``also``:
    ``probable_error_nm`` for ``datum_radius_m``), under its field's description."""
    keys = {k.key: k for t in describe(Scenario) for k in t.keys}
    for full, f, _ in _walk(Scenario, None):
        parent = full.rpartition(".")[0]
        for other in f.metadata.get("also", ()):
            keys[f"{parent}.{other}" if parent else other] = keys[full]
    return keys


def test_the_bundled_scenarios_are_found() -> None:
    assert {"paper", "drift-piw", "drift-raft", "drift-mixed"} <= set(BUNDLED)


@pytest.mark.parametrize("name", BUNDLED)
def test_describe_covers_every_key_of_every_bundled_scenario(name: str) -> None:
    described = _described()
    missing = _keys(_toml(name)) - set(described)
    assert not missing, f"{name}: keys not described: {sorted(missing)}"
    for key in _keys(_toml(name)):
        k = described[key]
        assert k.help.strip(), key


def _walk(cls: type, obj: Any, prefix: str = "") -> list[tuple[str, dataclasses.Field, Any]]:
    """Every leaf field of a loaded config tree, tables and arrays of tables walked: (dotted key, field, type)."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init:  # derived when the config is built (a case's frame), not a key
            continue
        full = f"{prefix}.{f.name}" if prefix else f.name
        tp, value = hints[f.name], None if obj is None else getattr(obj, f.name)
        args = typing.get_args(tp)
        if typing.get_origin(tp) is tuple and args and dataclasses.is_dataclass(args[0]):  # [[sar.objects]]
            out += [leaf for v in value or (None,) for leaf in _walk(args[0], v, full)]  # empty: its keys
        elif dataclasses.is_dataclass(tp):
            out += _walk(tp, value, full)
        elif any(dataclasses.is_dataclass(a) for a in args):  # an optional table (SARCase | None): its keys
            table = next(a for a in args if dataclasses.is_dataclass(a))
            out += _walk(table, value, full)
        else:
            out.append((full, f, tp))
    return out


@pytest.mark.parametrize("name", BUNDLED)
def test_every_field_of_the_loaded_scenario_has_help_and_a_unit_where_numeric(name: str) -> None:
    sc = load_scenario(name)
    described = _described()
    fields = _walk(Scenario, sc)
    assert len(fields) > 100  # the whole tree, [sar] included
    for key, f, tp in fields:
        assert f.metadata.get("help", "").strip(), f"{key}: no help"
        assert key in described, f"{key}: not described"
        if is_numeric(tp):
            assert described[key].unit, f"{key}: a number without a unit"
        else:
            assert not described[key].unit, f"{key}: a unit on a non-number"


def test_units_come_from_the_names() -> None:
    d = _described()
    assert (d["uav.e_max_wh"].unit, d["uav.max_accel_m_s2"].unit, d["time.dt_s"].unit) == ("Wh", "m/s^2", "s")
    assert (d["uav.cruise_speed_km_h"].unit, d["fleet.uav_start_m"].unit, d["camera.detect_p"].unit) == (
        "km/h",
        "m",
        "probability",
    )
    assert (d["fleet.uavs"].unit, d["sar.jibe_per_hour"].unit) == ("count", "1/h")


def test_an_undocumented_field_is_refused() -> None:
    @dataclasses.dataclass(frozen=True)
    class Bare:
        speed_m_s: float = 1.0

    with pytest.raises(TypeError, match=r"Bare\.speed_m_s .*not documented"):
        describe(Bare)


def test_describe_prints_a_scenario_file_of_the_defaults(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["scenario", "--describe"]) == 0
    text = capsys.readouterr().out
    for key in ("uavs = 5", "e_max_wh = 97.58", "[area.grid]", "[[sar.objects]]", "# seed ="):
        assert key in text, key
    assert "# float, Wh: Battery capacity E_max (Table 1)" in text
    f = tmp_path / "described.toml"
    f.write_text(text, encoding="utf-8")
    assert load_scenario(str(f)) == dataclasses.replace(Scenario(), sar=SARCase())  # the defaults, exactly


# The JSON Schema ---------------------------------------------------------------------------------------


def _schema() -> dict[str, Any]:
    return json_schema(Scenario, "seasar scenario file")


def _objects(schema: dict[str, Any], path: str = "") -> list[tuple[str, dict[str, Any]]]:
    out = []
    if schema.get("type") == "object":
        out.append((path, schema))
        for k, sub in schema["properties"].items():
            out += _objects(sub, f"{path}.{k}" if path else k)
    elif schema.get("type") == "array" and isinstance(schema.get("items"), dict):
        out += _objects(schema["items"], path)
    return out


def test_every_table_of_the_schema_is_closed_and_documented() -> None:
    schema = _schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    tables = dict(_objects(schema))
    assert {"", "area", "area.grid", "sar", "sar.objects", "sar.wind", "mavlink.rates", "uav"} <= set(tables)
    for path, t in tables.items():
        assert t["additionalProperties"] is False, path
        for k, sub in t["properties"].items():
            assert sub.get("description"), f"{path}.{k}"
    assert tables["sar.objects"]["required"] == ["kind"]
    uav = tables["uav"]["properties"]
    assert uav["e_max_wh"] == {
        "description": "Battery capacity E_max (Table 1) [Wh]",
        "type": "number",
        "default": 97.58,
    }
    assert tables["fleet"]["properties"]["uav_start"]["enum"] == ["random", "deck"]
    gcs = tables["faults"]["properties"]["gcs_m"]
    assert (gcs["prefixItems"], gcs["items"], gcs["minItems"]) == ([{"type": "number"}] * 2, False, 2)


def test_the_command_writes_the_schema(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "scenario.schema.json"
    assert main(["scenario", "--json-schema", str(out)]) == 0
    assert json.loads(out.read_text(encoding="utf-8")) == _schema()
    assert main(["scenario", "--json-schema"]) == 0
    assert json.loads(capsys.readouterr().out) == _schema()


def test_the_command_fails_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario"]) == 2
    assert main(["scenario", "--json-schema", str(tmp_path)]) == 2
    (tmp_path / "file").write_text("")
    assert main(["scenario", "--json-schema", str(tmp_path / "file" / "x.json")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and all(line.startswith("seasar") for line in err), err
    assert "required" in err[0] and "is a directory" in err[1] and "not a directory" in err[2]
    assert main(["scenario", "--json-schema", str(tmp_path / "new" / "folder" / "x.json")]) == 0  # made


jsonschema = pytest.importorskip(
    "jsonschema", reason="jsonschema is a dev dependency (pip install -e '.[dev]')"
)


def _validator() -> Any:
    schema = _schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("name", BUNDLED)
def test_the_schema_accepts_every_bundled_scenario(name: str) -> None:
    errors = [e.message for e in _validator().iter_errors(_toml(name))]
    assert not errors, errors


@pytest.mark.parametrize(
    ("edit", "where"),
    [
        (lambda d: d["fleet"].update(uavz=5), "uavz"),  # a misspelt key
        (lambda d: d.update(fleets={"uavs": 5}), "fleets"),  # a misspelt table
        (lambda d: d["area"]["grid"].update(cell=100.0), "cell"),  # in an inline table
        (lambda d: d["sar"]["objects"][0].update(knd="piw"), "knd"),  # in an array of tables
    ],
)
def test_the_schema_refuses_a_misspelt_key(edit: Any, where: str) -> None:
    data = _toml("drift-mixed")
    edit(data)
    errors = [e.message for e in _validator().iter_errors(data)]
    assert errors and any(where in m for m in errors), errors
    with pytest.raises(ConfigError, match="unknown key"):  # and the loader agrees
        from_dict(Scenario, data)


def test_the_schema_refuses_wrong_types_and_choices() -> None:
    v = _validator()
    assert list(v.iter_errors({"fleet": {"uavs": "5"}}))
    assert list(v.iter_errors({"fleet": {"uav_start": "boat"}}))
    assert list(v.iter_errors({"faults": {"gcs_m": [0.0, 0.0, 0.0]}}))
    assert not list(
        v.iter_errors({"uav": {"e_max_wh": 100}})
    )  # an integer is a number, as the loader reads it
