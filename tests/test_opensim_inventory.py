"""Real OpenSim files the importer cannot read yet: one error that lists *every* component of a
class it does not read, with its line, in file order (issue 20.4), and no false "malformed XML"
for OpenSim's class-qualified tags (``<HuntCrossleyForce::ContactParametersSet>``).

Oracles: the published models' own text (a regular-expression count of each unread class's
opening tags and their line numbers, independent of the XML parser), and a model written by
OpenSim 4.6 itself (child process) with Hunt-Crossley contact.
"""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

import musclesim as ms
from musclesim.errors import ModelFileError
from musclesim.exchange import export_osim

MODELS = Path(__file__).resolve().parents[1] / "assets" / "opensim_models"
UNREAD = {  # file: the classes it holds that the importer does not read
    "gait10dof18musc.osim": ("CustomJoint", "WeldJoint", "Millard2012EquilibriumMuscle",
                             "ConditionalPathPoint", "MovingPathPoint"),
    "leg6dof9musc.osim": ("CustomJoint", "WeldJoint", "CoordinateCouplerConstraint",
                          "Thelen2003Muscle", "ConditionalPathPoint", "MovingPathPoint"),
}


def _opening_tags(text: str, classes) -> list[tuple[int, str, str]]:
    """(line, class, name) of every ``<Class name="...">`` in ``text``, by regular expression."""
    pat = re.compile(r'<(' + "|".join(classes) + r')\s+name="([^"]*)"')
    return [(text.count("\n", 0, m.start()) + 1, m.group(1), m.group(2))
            for m in pat.finditer(text)]


@pytest.mark.parametrize("file", list(UNREAD))
def test_a_published_model_gets_one_error_listing_every_unread_component(file):
    path = MODELS / file
    expected = _opening_tags(path.read_text(), UNREAD[file])
    with pytest.raises(ModelFileError) as info:
        ms.load_model(path)
    err = info.value
    listed = [(int(m.group(1)), m.group(2), m.group(3)) for m in
              re.finditer(r"line (\d+): <(\w+) name='([^']*)'>", str(err))]
    assert listed == expected  # every one, in file order, with its line
    assert f"{len(expected)} components are not supported" in str(err)
    assert err.row == expected[0][0] and err.valid
    assert "well-formed" not in str(err)
    assert err.__cause__ is None
    # the error points to the readers that do read such a file; they read this one
    assert "read_osim_skeleton" in str(err) and "read_osim_muscles" in str(err)
    assert "OsimSystem" in str(err) and "examples/gait_model.py" in str(err)
    from musclesim.exchange import read_osim_muscles

    assert len(read_osim_muscles(path).muscles) == sum(
        u.startswith(("Millard", "Thelen")) for u in (t for _, t, _ in expected))


def test_a_published_model_fails_on_the_first_unread_component_not_a_later_one():
    # leg6dof9musc's first CustomJoint is on its line 351; the coupler constraint (line 1142)
    # used to be the only element named
    with pytest.raises(ModelFileError) as info:
        ms.load_model(MODELS / "leg6dof9musc.osim")
    assert info.value.row == 351 and "CoordinateCouplerConstraint name='pat_angle_r'" in str(
        info.value)


def test_a_customjoint_names_the_functions_it_moves_through():
    with pytest.raises(ModelFileError) as info:
        ms.load_model(MODELS / "gait10dof18musc.osim")
    text = str(info.value)
    pelvis = next(ln for ln in text.splitlines() if "<CustomJoint name='ground_pelvis'" in ln)
    knee = next(ln for ln in text.splitlines() if "<CustomJoint name='knee_r'" in ln)
    assert "LinearFunction" in pelvis and "Spline" not in pelvis  # the pelvis is linear
    assert "SimmSpline" in knee  # the knee translations are spline-coupled


QUALIFIED = """
        <HuntCrossleyForce name="heel_contact_force">
          <HuntCrossleyForce::ContactParametersSet name="contact_parameters">
            <objects>
              <HuntCrossleyForce::ContactParameters>
                <geometry>heel_sphere floor</geometry>
                <stiffness>1e6</stiffness>
              </HuntCrossleyForce::ContactParameters>
            </objects>
          </HuntCrossleyForce::ContactParametersSet>
        </HuntCrossleyForce>"""


def test_class_qualified_tags_are_not_malformed_xml(tmp_path):
    text = export_osim(ms.load_model(), tmp_path / "jumper.osim").read_text()
    at = text.index("<objects>", text.index("<ForceSet")) + len("<objects>")
    path = tmp_path / "contact.osim"
    path.write_text(text[:at] + QUALIFIED + text[at:])
    line = path.read_text().count("\n", 0, path.read_text().index("<HuntCrossleyForce ")) + 1
    with pytest.raises(ModelFileError) as info:
        ms.load_model(path)
    err = info.value
    assert "well-formed" not in str(err)
    assert err.row == line and "HuntCrossleyForce name='heel_contact_force'" in str(err)


OPENSIM_CONTACT_MODEL = r"""
import sys, opensim as osim
m = osim.Model(); m.setName("ball")
b = osim.Body("ball", 1.0, osim.Vec3(0), osim.Inertia(0.01))
m.addBody(b)
j = osim.PinJoint("pin", m.getGround(), osim.Vec3(0, 1, 0), osim.Vec3(0), b, osim.Vec3(0),
                  osim.Vec3(0))
m.addJoint(j)
floor = osim.ContactHalfSpace(osim.Vec3(0), osim.Vec3(0, 0, -1.5707963267948966),
                              m.getGround(), "floor")
ball = osim.ContactSphere(0.05, osim.Vec3(0), b, "ball_sphere")
m.addContactGeometry(floor); m.addContactGeometry(ball)
hc = osim.HuntCrossleyForce(); hc.setName("contact")
hc.addGeometry("floor"); hc.addGeometry("ball_sphere"); hc.setStiffness(1e6)
m.addForce(hc)
m.finalizeConnections(); m.initSystem()
m.printToXML(sys.argv[1])
"""


@pytest.mark.skipif(importlib.util.find_spec("opensim") is None,
                    reason="needs the opensim package (pip install -e '.[opensim]')")
def test_a_model_opensim_wrote_with_hunt_crossley_contact_is_read_not_misreported(tmp_path):
    path = tmp_path / "ball.osim"
    subprocess.run([sys.executable, "-c", OPENSIM_CONTACT_MODEL, str(path)], check=True,
                   capture_output=True, timeout=300)
    assert "HuntCrossleyForce::ContactParametersSet" in path.read_text()
    with pytest.raises(ModelFileError) as info:
        ms.load_model(path)
    text = str(info.value)
    assert "well-formed" not in text
    for cls in ("ContactHalfSpace", "ContactSphere", "HuntCrossleyForce"):
        assert f"<{cls} name=" in text, text
