"""Task sets and actuator sets in OpenSim 1.x/2.x layouts, read as OpenSim 4.6 reads them."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tsmc.errors import FileFormatError
from tsmc.io.legacy import TYPE_RENAMES
from tsmc.io.setups import ActuatorSpec, read_actuator_set, read_cmc_tasks

LEGACY_DATA = Path(__file__).parent / "data" / "legacy"
V1_ACTUATORS = LEGACY_DATA / "gait2354_RRA_Actuators_v1.xml"
KINDS = {"CoordinateActuator": "coordinate", "PointActuator": "point",
         "TorqueActuator": "torque"}


def _write(folder: Path, text: str, name: str = "set.xml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _copy(source: Path, folder: Path) -> Path:
    """OpenSim may write beside what it reads: it reads a copy."""
    target = folder / source.name
    shutil.copyfile(source, target)
    return target


_READ_FORCE_SET = """
import json, sys
import opensim
opensim.Logger.removeFileSink()
forces = opensim.ForceSet(sys.argv[1])
print(json.dumps([
    {"class": f.getConcreteClassName(), "name": f.getName(),
     **{f.getPropertyByIndex(k).getName(): f.getPropertyByIndex(k).toString()
        for k in range(f.getNumProperties())}}
    for f in (forces.get(i) for i in range(forces.getSize()))]))
"""


def _opensim_actuator(force: dict[str, str]) -> ActuatorSpec:
    """What OpenSim 4.6 read (its property texts), as an :class:`ActuatorSpec`."""

    def text(name: str) -> str:
        # An optional string property prints in parentheses: "(pelvis)".
        return force[name].strip("()")

    def vector(name: str) -> tuple[float, float, float]:
        x, y, z = (float(v) for v in text(name).split())
        return (x, y, z)

    kind = KINDS[force["class"]]
    common = {"name": force["name"], "kind": kind,
              "optimal_force": float(text("optimal_force")),
              "min_control": float(text("min_control")),
              "max_control": float(text("max_control")),
              "enabled": text("appliesForce") == "true"}
    if kind == "coordinate":
        return ActuatorSpec(target=text("coordinate"), **common)
    if kind == "point":
        return ActuatorSpec(target=text("body"), point=vector("point"),
                            point_is_global=text("point_is_global") == "true",
                            direction=vector("direction"),
                            force_is_global=text("force_is_global") == "true", **common)
    return ActuatorSpec(target=text("bodyA"), body_b=text("bodyB") or None,
                        axis=vector("axis"),
                        torque_is_global=text("torque_is_global") == "true", **common)


def _opensim_actuators(opensim, path: Path) -> tuple[ActuatorSpec, ...]:
    """OpenSim 4.6's reading of ``path``, in a process of its own: OpenSim keeps the
    ``<defaults>`` of every file it has read as the defaults of later files."""
    del opensim  # the fixture skips the test when OpenSim is not installed
    done = subprocess.run([sys.executable, "-c", _READ_FORCE_SET, str(path)], check=True,
                          capture_output=True, text=True, cwd=path.parent, timeout=120)
    return tuple(_opensim_actuator(force) for force in json.loads(done.stdout.splitlines()[-1]))


# --- against OpenSim 4.6 ------------------------------------------------------------------


@pytest.mark.parametrize("name", ["gait2392_CMC_Tasks.xml", "gait2392_RRA_Tasks.xml"])
def test_rdcmc_task_sets_agree_with_opensim(data_dir: Path, opensim, tmp_path: Path,
                                           name: str) -> None:
    path = _copy(data_dir / "legacy" / name, tmp_path)
    assert "<rdCMC_TaskSet" in path.read_text()
    tasks = read_cmc_tasks(path)
    reference = opensim.CMC_TaskSet(str(path))
    assert len(tasks) == reference.getSize() == 23
    for mine, i in zip(tasks, range(reference.getSize()), strict=True):
        joint = opensim.CMC_Joint.safeDownCast(reference.get(i))
        assert joint is not None
        assert (mine.name, mine.coordinate) == (joint.getName(), joint.getCoordinateName())
        assert (mine.kp, mine.kv, mine.ka) == (joint.getKP(0), joint.getKV(0), joint.getKA(0))
        assert mine.weight == joint.getWeight(0)
        assert (mine.active, mine.on) == (joint.getActive(0), joint.getOn())


def test_v1_actuator_set_agrees_with_opensim(opensim, tmp_path: Path) -> None:
    path = _copy(V1_ACTUATORS, tmp_path)
    mine = read_actuator_set(path)
    reference = _opensim_actuators(opensim, path)
    assert len(mine) == len(reference) == 23
    assert [a.kind for a in mine].count("point") == 3
    assert [a.kind for a in mine].count("torque") == 3
    assert mine == reference


def test_v1_actuator_set_reads_as_its_opensim4_twin(data_dir: Path) -> None:
    """The legacy fixture holds gait2354's RRA actuators: both layouts read the same."""
    assert read_actuator_set(V1_ACTUATORS) == read_actuator_set(
        data_dir / "gait2354" / "gait2354_RRA_Actuators.xml")


UNVERSIONED = """<ForceSet name="s">
  <defaults>
    <PointActuator name="default"><direction_A> 0 0 1 </direction_A></PointActuator>
    <Torque name="default"><direction_A> 0 1 0 </direction_A></Torque>
  </defaults>
  <objects>
    <PointActuator name="takes_default"><body_B> pelvis </body_B></PointActuator>
    <PointActuator name="local"><body_B> pelvis </body_B><direction_A> 0 2 0 </direction_A>
      <force_is_global> false </force_is_global><point_is_global> true </point_is_global>
    </PointActuator>
    <Force name="pushes"><body_B> torso </body_B><point_B> 1 2 3 </point_B>
      <min_control> -3 </min_control></Force>
    <Torque name="no_axis"><body_A> ground </body_A><body_B> pelvis </body_B></Torque>
    <TorqueActuator name="modern"><bodyA> pelvis </bodyA><axis> 1 0 0 </axis>
      <torque_is_global> false </torque_is_global></TorqueActuator>
    <GeneralizedForce name="q"><coordinate> q </coordinate><isDisabled> true </isDisabled>
    </GeneralizedForce>
  </objects>
</ForceSet>"""


def test_unversioned_defaults_and_absent_vectors_agree_with_opensim(opensim,
                                                                   tmp_path: Path) -> None:
    """Before version 10905 the vectors are reversed once an object has them, from its
    ``<defaults>`` twin or from OpenSim's default; an old type name's default is unused."""
    path = _write(tmp_path, UNVERSIONED)
    mine = read_actuator_set(path)
    assert mine == _opensim_actuators(opensim, path)
    by_name = {a.name: a for a in mine}
    # The PointActuator default's direction, reversed as read, then reversed again.
    assert by_name["pushes"].direction == by_name["takes_default"].direction == (0.0, 0.0, 1.0)
    assert by_name["pushes"].force_is_global is True
    assert by_name["local"].direction == (-0.0, -2.0, -0.0)
    # The <Torque> default is not applied: OpenSim's axis (0, 0, 1), reversed.
    assert by_name["no_axis"].axis == (-0.0, -0.0, -1.0)
    assert by_name["modern"].axis == (-1.0, -0.0, -0.0)
    assert by_name["local"].force_is_global is False
    assert by_name["q"].enabled is False


def test_versioned_file_keeps_its_names(opensim, tmp_path: Path) -> None:
    """From version 10905 on, ``direction`` is read as written, even in an ``<ActuatorSet>``."""
    text = ('<OpenSimDocument Version="20302"><ActuatorSet><objects>'
            '<PointActuator name="F"><body> pelvis </body><direction> 0 1 0 </direction>'
            '</PointActuator><GeneralizedForce name="r"><coordinate>q</coordinate>'
            '</GeneralizedForce></objects></ActuatorSet></OpenSimDocument>')
    path = _write(tmp_path, text)
    mine = read_actuator_set(path)
    assert mine == _opensim_actuators(opensim, path)
    assert mine[0].direction == (0.0, 1.0, 0.0) and mine[0].force_is_global is False


_READ_TASK_SET = """
import json, sys
import opensim
opensim.Logger.removeFileSink()
tasks = opensim.CMC_TaskSet(sys.argv[1])
joints = [opensim.CMC_Joint.safeDownCast(tasks.get(i)) for i in range(tasks.getSize())]
print(json.dumps([[j.getName(), j.getCoordinateName(), j.getOn(), j.getActive(0),
                   j.getWeight(0), j.getKP(0), j.getKV(0), j.getKA(0)] for j in joints]))
"""

TASKS_WITH_DEFAULTS = """<OpenSimDocument Version="20302"><rdCMC_TaskSet name="t">
<defaults>
  <rdCMC_Joint name="default"><kp> 7 </kp><on> false </on></rdCMC_Joint>
  <CMC_Joint name="default"><kv> 3 </kv><weight> 2 2 2 </weight></CMC_Joint>
</defaults>
<objects>
  <rdCMC_Joint name="a"><coordinate> q </coordinate><active> true false false </active>
  </rdCMC_Joint>
  <CMC_Joint name="b"><coordinate> r </coordinate><kp> 5 1 1 </kp></CMC_Joint>
</objects>
</rdCMC_TaskSet></OpenSimDocument>"""


def test_task_defaults_agree_with_opensim(opensim, tmp_path: Path) -> None:
    """The ``CMC_Joint`` default applies to ``rdCMC_Joint`` entries; an ``rdCMC_Joint``
    default applies to none. OpenSim runs in a process of its own (it keeps defaults)."""
    del opensim  # the fixture skips the test when OpenSim is not installed
    path = _write(tmp_path, TASKS_WITH_DEFAULTS)
    done = subprocess.run([sys.executable, "-c", _READ_TASK_SET, str(path)], check=True,
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    theirs = [tuple(row) for row in json.loads(done.stdout.splitlines()[-1])]
    mine = [(t.name, t.coordinate, t.on, t.active, t.weight, t.kp, t.kv, t.ka)
            for t in read_cmc_tasks(path)]
    assert mine == theirs
    assert mine[0][2:] == (True, True, 2.0, 1.0, 3.0, 1.0)


# --- names and errors ---------------------------------------------------------------------


def test_every_old_type_name_reads_as_the_new(tmp_path: Path) -> None:
    body = {"CoordinateActuator": "<coordinate>q</coordinate>",
            "PointActuator": "<body>b</body>", "TorqueActuator": "<bodyA>b</bodyA>"}
    for old, new in TYPE_RENAMES.items():
        if new not in body:
            continue
        text = (f'<OpenSimDocument Version="30000"><ForceSet><objects><{old} name="a">'
                f'{body[new]}</{old}></objects></ForceSet></OpenSimDocument>')
        (spec,) = read_actuator_set(_write(tmp_path, text))
        assert spec.kind == KINDS[new]


NAMED_AS_WRITTEN = [
    # (reader, text, line, text the message must contain)
    (read_cmc_tasks, '<OpenSimDocument Version="20302">\n<rdCMC_TaskSet><objects>\n'
     '<rdCMC_Joint name="hip"><coordinate>q</coordinate>\n<kp>fast</kp>'
     '</rdCMC_Joint></objects></rdCMC_TaskSet></OpenSimDocument>', 4,
     "rdCMC_TaskSet/objects/rdCMC_Joint[@name='hip']/kp: expected numeric values"),
    (read_actuator_set, "<ActuatorSet><objects>\n<Force name='F'><body_B>b</body_B>\n"
     "<point_B>1 2</point_B></Force></objects></ActuatorSet>", 3,
     "ActuatorSet/objects/Force[@name='F']/point_B: expected 3 numeric values"),
]


@pytest.mark.parametrize(("reader", "text", "line", "expected"), NAMED_AS_WRITTEN)
def test_messages_name_elements_as_written(tmp_path: Path, reader, text: str, line: int,
                                           expected: str) -> None:
    with pytest.raises(FileFormatError) as caught:
        reader(_write(tmp_path, text))
    assert caught.value.line == line
    assert expected in str(caught.value)


def test_versioned_force_needs_opensim4_names(tmp_path: Path) -> None:
    """``body_B`` is read as the body only in files before version 10905, as OpenSim does."""
    text = '<OpenSimDocument Version="20302"><ActuatorSet><objects>\n' \
           '<Force name="F"><body_B>pelvis</body_B></Force></objects></ActuatorSet>' \
           '</OpenSimDocument>'
    with pytest.raises(FileFormatError, match=r":2: .*Force\[@name='F'\]: <body> is required"):
        read_actuator_set(_write(tmp_path, text))


@pytest.mark.parametrize("version", ["2.3", "", "abc"])
def test_malformed_document_version(tmp_path: Path, version: str) -> None:
    text = f'<OpenSimDocument Version="{version}">\n<ForceSet/></OpenSimDocument>'
    with pytest.raises(FileFormatError, match=":1: .*Version .* is not an integer"):
        read_actuator_set(_write(tmp_path, text))


@pytest.mark.parametrize(("reader", "expected"), [
    (read_cmc_tasks, "<CMC_TaskSet> or <rdCMC_TaskSet>"),
    (read_actuator_set, "<ForceSet> or <ActuatorSet>"),
])
def test_wrong_root_names_the_old_tags_too(tmp_path: Path, reader, expected: str) -> None:
    with pytest.raises(FileFormatError, match=f"expected a {expected} element"):
        reader(_write(tmp_path, "<OpenSimDocument Version='20302'><ControlSet/>"
                                "</OpenSimDocument>"))
