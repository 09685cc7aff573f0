"""Reading OpenSim model files: export -> ``ms.load_model("x.osim")`` -> the same model, and
every unsupported element named with its line (hand-edited variants of an exported file).

The importer reads the XML itself (lxml), so these tests do not need the ``opensim`` package.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from _model_files import postures
from lxml import etree

import musclesim as ms
from musclesim.cli import main
from musclesim.errors import ModelFileError
from musclesim.exchange import convert_osim, export_osim, load_osim

ROUND_OFF = 1e-13  # relative; measured <= 2e-16


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.fixture(scope="module")
def model():
    return ms.load_model()


@pytest.fixture(scope="module")
def exported(model, tmp_path_factory) -> Path:
    return export_osim(model, tmp_path_factory.mktemp("osim") / "jumper.osim")


@pytest.fixture(scope="module")
def imported(exported, tmp_path_factory):
    return load_osim(exported, tmp_path_factory.mktemp("converted"))


# --- round trip --------------------------------------------------------------------------------
def test_load_model_routes_osim_files(exported, model):
    back = ms.load_model(exported)
    assert isinstance(back, ms.Model)
    assert back.description.file.suffix == ".toml"  # the converted files musclesim reads
    assert back.joint_names == model.joint_names and back.muscle_names == model.muscle_names


@pytest.mark.parametrize("k", range(6))
def test_round_trip_oracles(imported, model, k):
    q = postures(model)[k]
    assert rel(imported.mass_matrix(q), model.mass_matrix(q)) < ROUND_OFF
    assert rel(imported.gravity(q), model.gravity(q)) < ROUND_OFF
    assert rel(imported.musculotendon_lengths(q), model.musculotendon_lengths(q)) < ROUND_OFF
    assert rel(imported.moment_arms(q), model.moment_arms(q)) < ROUND_OFF
    x = model.pack(q, np.linspace(-1, 1, 4), np.full(8, 0.3), np.linspace(100, 900, 8))
    assert rel(imported.accelerations(x), model.accelerations(x)) < ROUND_OFF


@pytest.mark.parametrize("q_mtp, qd_mtp", [(-0.004, 0.0), (-0.002, -0.3), (-0.01, 0.5),
                                           (0.003, -1.0)])
def test_round_trip_heel_torque(imported, model, q_mtp, qd_mtp):
    q, qd = np.array([q_mtp, 0.2, -0.3, 0.3]), np.array([qd_mtp, 0.0, 0.0, 0.0])
    assert np.array_equal(imported.heel_torque(q, qd), model.heel_torque(q, qd))


def test_round_trip_standing_state_and_description(imported, model):
    assert rel(imported.standing_state(), model.standing_state()) < ROUND_OFF
    a, b = imported.description, model.description
    assert a.muscles == b.muscles  # F0 per leg (max_isometric_force / legs), exact degrees
    assert a.paths == b.paths
    assert (a.legs, a.gravity, a.joints, a.activation, a.heel, a.standing, a.friction,
            a.passive_moments) == (b.legs, b.gravity, b.joints, b.activation, b.heel,
                                   b.standing, b.friction, b.passive_moments)
    assert imported.joint_ranges == model.joint_ranges


def test_convert_writes_editable_model_files(exported, model, tmp_path):
    toml = convert_osim(exported, tmp_path / "edit")
    assert toml == tmp_path / "edit" / "jumper.toml"
    for rel_path in ("urdf/jumper.urdf", "muscles/muscles.csv", "muscles/path_points.csv"):
        assert (tmp_path / "edit" / rel_path).is_file()
    again = ms.load_model(toml)
    q = postures(model)[1]
    assert rel(again.moment_arms(q), model.moment_arms(q)) < ROUND_OFF
    assert "SOL,uniaxial,6219.0" in (tmp_path / "edit" / "muscles/muscles.csv").read_text()


def test_without_musclesim_comments_legs_default_to_one(exported, model, tmp_path):
    """A file without the musclesim-settings comment (e.g. re-saved by OpenSim): legs = 1 and
    F0 the whole max_isometric_force; the same dynamics."""
    tree = etree.parse(str(exported))
    for c in list(tree.getroot().iter(etree.Comment)):
        c.getparent().remove(c)
    path = tmp_path / "plain.osim"
    tree.write(str(path))
    back = ms.load_model(path)
    assert back.legs == 1
    assert np.array_equal(back.muscles.F0, 2 * model.muscles.F0)
    assert back.description.joints == model.description.joints  # roles by chain order
    q = postures(model)[2]
    st = model.unpack(model.pack(q, np.zeros(4), np.full(8, 0.2), np.linspace(50, 500, 8)))
    x_ours = model.pack(st.q, st.qd, st.a, st.F)
    x_back = back.pack(st.q, st.qd, st.a, 2 * st.F)
    assert rel(back.accelerations(x_back), model.accelerations(x_ours)) < ROUND_OFF


def test_cli_export_osim(tmp_path, capsys, model):
    out = tmp_path / "cli.osim"
    assert main(["export-osim", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert etree.parse(str(out)).getroot().tag == "OpenSimDocument"
    edited = tmp_path / "m.osim"
    assert main(["export-osim", "--model", str(model.description.file), str(edited)]) == 0
    assert main(["export-osim", "--model", str(tmp_path / "missing.toml"), str(edited)]) == 2


def test_missing_file(tmp_path):
    with pytest.raises(ModelFileError, match="file not found"):
        ms.load_model(tmp_path / "nothing.osim")


# --- unsupported content -----------------------------------------------------------------------
def _sub(parent, tag, text=None, **attrib):
    el = etree.SubElement(parent, tag, **attrib)
    el.text = text
    return el


def _find(root, xpath):
    hits = root.xpath(xpath)
    assert hits, xpath
    return hits[0]


def rename(xpath: str, tag: str) -> Callable:
    def edit(root):
        _find(root, xpath).tag = tag
    return edit


def add_wrap_object(root):
    body = _find(root, "//Body[@name='shank']")
    objs = _sub(_sub(body, "WrapObjectSet"), "objects")
    w = _sub(objs, "WrapCylinder", name="knee_wrap")
    _sub(w, "radius", "0.05")


def add_path_wrap(root):
    path = _find(root, "//DeGrooteFregly2016Muscle[@name='GAS']/GeometryPath")
    objs = _sub(_sub(path, "PathWrapSet"), "objects")
    _sub(_sub(objs, "PathWrap", name="GAS-knee_wrap"), "wrap_object", "knee_wrap")


def add_force(tag, name, **children):
    def edit(root):
        f = _sub(_find(root, "//ForceSet/objects"), tag, name=name)
        for k, v in children.items():
            _sub(f, k, v)
    return edit


def add_model_set(set_tag, tag, name, **children):
    def edit(root):
        model = _find(root, "/OpenSimDocument/Model")
        found = model.find(set_tag)
        the_set = found if found is not None else _sub(model, set_tag, name=set_tag.lower())
        objs = the_set.find("objects")
        el = _sub(objs if objs is not None else _sub(the_set, "objects"), tag, name=name)
        for k, v in children.items():
            _sub(el, k, v)
    return edit


def add_body_component(root):
    comps = _find(root, "//Body[@name='foot']/components")
    c = _sub(comps, "ContactSphere", name="heel_contact")
    _sub(c, "radius", "0.02")


def set_text(xpath: str, text: str) -> Callable:
    def edit(root):
        _find(root, xpath).text = text
    return edit


def set_attr(xpath: str, key: str, value: str) -> Callable:
    def edit(root):
        _find(root, xpath).set(key, value)
    return edit


def add_property(xpath: str, tag: str, text: str) -> Callable:
    def edit(root):
        _sub(_find(root, xpath), tag, text)
    return edit


KNEE = "//PinJoint[@name='knee']"
UNSUPPORTED = {  # case: (edit, xpath of the element named, words the message must contain)
    "CustomJoint": (rename(KNEE, "CustomJoint"), "//CustomJoint", ["CustomJoint", "knee",
                                                                   "PinJoint"]),
    "WeldJoint": (rename("//PinJoint[@name='hip']", "WeldJoint"), "//WeldJoint",
                  ["WeldJoint", "hip"]),
    "WrapCylinder": (add_wrap_object, "//WrapCylinder", ["WrapCylinder", "knee_wrap"]),
    "PathWrap": (add_path_wrap, "//PathWrap", ["PathWrap", "GAS"]),
    "ConditionalPathPoint": (rename("//PathPoint[@name='VAS-P3']", "ConditionalPathPoint"),
                             "//ConditionalPathPoint", ["ConditionalPathPoint", "VAS-P3",
                                                        "VAS"]),
    "MovingPathPoint": (rename("//PathPoint[@name='RF-P3']", "MovingPathPoint"),
                        "//MovingPathPoint", ["MovingPathPoint", "RF-P3"]),
    "FunctionBasedPath": (rename("//DeGrooteFregly2016Muscle[@name='TA']/GeometryPath",
                                 "FunctionBasedPath"), "//FunctionBasedPath",
                          ["FunctionBasedPath", "TA"]),
    "Thelen2003Muscle": (rename("//DeGrooteFregly2016Muscle[@name='SOL']", "Thelen2003Muscle"),
                         "//Thelen2003Muscle", ["Thelen2003Muscle", "SOL",
                                                "DeGrooteFregly2016Muscle"]),
    "Millard2012EquilibriumMuscle": (
        rename("//DeGrooteFregly2016Muscle[@name='VAS']", "Millard2012EquilibriumMuscle"),
        "//Millard2012EquilibriumMuscle", ["Millard2012EquilibriumMuscle", "VAS"]),
    "CoordinateLimitForce": (add_force("CoordinateLimitForce", "knee_limit", coordinate="knee"),
                             "//CoordinateLimitForce", ["CoordinateLimitForce", "knee_limit"]),
    "HuntCrossleyForce": (add_force("HuntCrossleyForce", "heel_contact_force"),
                          "//HuntCrossleyForce", ["HuntCrossleyForce", "heel_contact_force"]),
    "ContactSphere in ContactGeometrySet": (
        add_model_set("ContactGeometrySet", "ContactSphere", "heel_sphere", radius="0.02"),
        "//ContactSphere", ["ContactSphere", "heel_sphere", "contact geometry"]),
    "ContactSphere on a body": (add_body_component, "//ContactSphere",
                                ["ContactSphere", "heel_contact", "contact geometry"]),
    "CoordinateCouplerConstraint": (
        add_model_set("ConstraintSet", "CoordinateCouplerConstraint", "knee_coupling"),
        "//CoordinateCouplerConstraint", ["CoordinateCouplerConstraint", "knee_coupling"]),
    "PrescribedController": (
        add_model_set("ControllerSet", "PrescribedController", "excitations"),
        "//PrescribedController", ["PrescribedController", "excitations", "controller"]),
    "other heel law": (set_text("//ExpressionBasedCoordinateForce/expression",
                                "-20000*q-260*qdot"), "//ExpressionBasedCoordinateForce/"
                       "expression", ["expression", "-20000*q-260*qdot",
                                      "max(0,-K*q-C*qdot)*(1-step(q))"]),
    "second coordinate force": (add_force("ExpressionBasedCoordinateForce", "knee_spring",
                                          coordinate="knee", expression="-10*q"),
                                "//ExpressionBasedCoordinateForce[@name='knee_spring']",
                                ["ExpressionBasedCoordinateForce", "knee_spring"]),
    "fiber damping": (set_text("//DeGrooteFregly2016Muscle[@name='HAMS']/fiber_damping",
                               "0.01"), "//DeGrooteFregly2016Muscle[@name='HAMS']/fiber_damping",
                      ["fiber_damping", "HAMS"]),
    "rigid tendon": (set_text("//DeGrooteFregly2016Muscle[@name='RF']/ignore_tendon_compliance",
                              "true"),
                     "//DeGrooteFregly2016Muscle[@name='RF']/ignore_tendon_compliance",
                     ["ignore_tendon_compliance", "RF"]),
    "locked coordinate": (add_property("//Coordinate[@name='ankle']", "locked", "true"),
                          "//Coordinate[@name='ankle']/locked", ["locked", "ankle"]),
    "joint axis out of the plane": (set_text(f"{KNEE}/frames/PhysicalOffsetFrame[1]/orientation",
                                             "0 0 0"), KNEE, ["knee", "turns about", "-z"]),
    "OpenSim 3 file": (set_attr("/OpenSimDocument", "Version", "30000"), "/OpenSimDocument",
                       ["30000", "OpenSim 4"]),
    "unknown element": (add_property("//Body[@name='thigh']", "VisibleObject", ""),
                        "//VisibleObject", ["VisibleObject", "thigh"]),
}


@pytest.mark.parametrize("case", list(UNSUPPORTED))
def test_unsupported_elements_are_named_with_their_line(exported, tmp_path, case):
    edit, xpath, words = UNSUPPORTED[case]
    tree = copy.deepcopy(etree.parse(str(exported)))
    edit(tree.getroot())
    path = tmp_path / "variant.osim"
    tree.write(str(path), xml_declaration=True, encoding="UTF-8")
    line = _find(etree.parse(str(path)).getroot(), xpath).sourceline
    with pytest.raises(ModelFileError) as info:
        ms.load_model(path)
    err = info.value
    assert err.file == str(path) and err.row == line, str(err)
    for w in words:
        assert w in str(err), (w, str(err))
    assert err.valid  # says what is supported
    assert err.__cause__ is None and (err.__context__ is None or err.__suppress_context__)


@pytest.mark.parametrize("cut", [0.3, 0.7])
def test_malformed_xml_is_a_model_file_error(exported, tmp_path, cut):
    text = exported.read_text()
    path = tmp_path / "broken.osim"
    path.write_text(text[: int(len(text) * cut)])
    with pytest.raises(ModelFileError, match="not well-formed XML") as info:
        ms.load_model(path)
    err = info.value
    assert err.row is not None and err.row > 1
    assert err.__suppress_context__  # no traceback from the XML parser


def test_mismatched_tag_names_the_line(exported, tmp_path):
    lines = exported.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if "<mass>" in ln)
    lines[k] = lines[k].replace("</mass>", "</masss>")
    path = tmp_path / "typo.osim"
    path.write_text("\n".join(lines))
    with pytest.raises(ModelFileError) as info:
        ms.load_model(path)
    assert info.value.row == k + 1 and "mass" in str(info.value)


def test_no_heel_point_without_settings(exported, tmp_path):
    tree = etree.parse(str(exported))
    for c in list(tree.getroot().iter(etree.Comment)):
        c.getparent().remove(c)
    mk = _find(tree.getroot(), "//Marker[@name='heel']")
    mk.getparent().remove(mk)
    path = tmp_path / "noheel.osim"
    tree.write(str(path))
    with pytest.raises(ModelFileError, match="Marker 'heel'"):
        ms.load_model(path)


def test_verbose_opensim_4_content_is_accepted(exported, model, tmp_path):
    """What OpenSim 4.0 files carry besides the physics: empty WrapObjectSets on every frame,
    FrameGeometry with input_transform, mesh display geometry (skipped), markers, probes-free
    empty sets, relative socket paths ('..')."""
    tree = etree.parse(str(exported))
    root = tree.getroot()
    for xp in ("//Ground", "//Body[@name='foot']", "//Body[@name='thigh']/components/"
               "PhysicalOffsetFrame[1]"):
        ws = _sub(_find(root, xp), "WrapObjectSet", name="wrapobjectset")
        _sub(ws, "objects")
        _sub(ws, "groups")
    fg = _sub(_find(root, "//Body[@name='shank']"), "FrameGeometry", name="frame_geometry")
    _sub(fg, "socket_frame", "..")
    _sub(fg, "input_transform", "")
    comps = _find(root, "//Body[@name='hat']/components")
    frame = _sub(comps, "PhysicalOffsetFrame", name="hat_mesh_frame")
    _sub(frame, "socket_parent", "..")
    _sub(frame, "translation", "0 0.3 0")
    _sub(frame, "orientation", "-0 0 -0")
    mesh = _sub(_sub(frame, "attached_geometry"), "Mesh", name="torso")
    _sub(mesh, "mesh_file", "torso.vtp")
    _sub(_find(root, "//MarkerSet/objects"), "Marker", name="C7").extend(
        [etree.fromstring("<socket_parent_frame>/bodyset/hat</socket_parent_frame>"),
         etree.fromstring("<location>0 0.5 0</location>")])
    _sub(_sub(_find(root, "/OpenSimDocument/Model"), "ProbeSet", name="probeset"), "objects")
    path = tmp_path / "verbose.osim"
    tree.write(str(path))
    back = ms.load_model(path)
    q = postures(model)[3]
    assert rel(back.mass_matrix(q), model.mass_matrix(q)) < ROUND_OFF
    assert rel(back.moment_arms(q), model.moment_arms(q)) < ROUND_OFF
