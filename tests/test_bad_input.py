"""Bad model files raise the package's own ModelFileError naming the file, the row and the field.

Each test copies the shipped ``assets/`` to ``tmp_path``, breaks one thing, and loads the copy.
Rows are file lines (1 = the CSV header); for the TOML, the line of the key.
"""

from __future__ import annotations

import pytest
from _model_files import check, edit, line_of, load_error

import musclesim as ms


def test_shipped_copy_loads(assets):
    m = ms.load_model(assets / "jumper.toml")
    assert m.muscle_names == ("SOL", "GAS", "OPF", "TA", "VAS", "RF", "HAMS", "GMAX")


def test_urdf_that_does_not_parse(assets):
    urdf = assets / "urdf" / "jumper.urdf"
    row = line_of(urdf, '<link name="shank">')
    edit(urdf, '<link name="shank">', '<link name="shank"')  # unclosed start tag
    err = load_error(assets)
    check(err, urdf, row + 1, "link", "does not parse")


def test_urdf_truncated(assets):
    urdf = assets / "urdf" / "jumper.urdf"
    edit(urdf, "</robot>", "")
    err = load_error(assets)
    n_lines = len(urdf.read_text().splitlines())
    assert err.row is not None and err.row >= n_lines
    check(err, urdf, err.row, "robot", "does not parse")


def test_path_link_missing_from_urdf_suggests_closest(assets):
    pts = assets / "muscles" / "path_points.csv"
    row = line_of(pts, "GAS,1,thigh")
    edit(pts, "GAS,1,thigh", "GAS,1,thihg")
    err = load_error(assets)
    check(err, pts, row, "link", "'thihg'", "did you mean 'thigh'?")


def test_missing_column(assets):
    csv = assets / "muscles" / "muscles.csv"
    text = csv.read_text().splitlines()
    header = text[0].split(",")
    k = header.index("tendon_slack_length_m")
    csv.write_text("\n".join(",".join(c for i, c in enumerate(line.split(",")) if i != k)
                             for line in text) + "\n")
    err = load_error(assets)
    check(err, csv, 1, "tendon_slack_length_m", "missing column")


def test_unknown_column(assets):
    csv = assets / "muscles" / "muscles.csv"
    edit(csv, "optimal_fiber_length_m", "optimal_fibre_length_m")
    err = load_error(assets)
    check(err, csv, 1, "optimal_fibre_length_m", "unknown column", "optimal_fiber_length_m")


@pytest.mark.parametrize("value,words", [("6l71", ("not a number",)),
                                         ("nan", ("not finite",)),
                                         ("0", ("must be positive",)),
                                         ("-6171", ("must be positive",))],
                         ids=["non-numeric", "nan", "zero", "negative"])
def test_bad_F0(assets, value, words):
    csv = assets / "muscles" / "muscles.csv"
    row = line_of(csv, "VAS,uniaxial,6171")
    edit(csv, "VAS,uniaxial,6171", f"VAS,uniaxial,{value}")
    err = load_error(assets)
    check(err, csv, row, "max_isometric_force_N", *words)
    assert "valid:" in str(err)


def test_non_numeric_path_coordinate(assets):
    pts = assets / "muscles" / "path_points.csv"
    row = line_of(pts, "TA,2,shank,0.03345")
    edit(pts, "TA,2,shank,0.03345", "TA,2,shank,O.03345")
    err = load_error(assets)
    check(err, pts, row, "x_m", "'O.03345'", "not a number")


def test_muscle_with_one_path_point(assets):
    pts = assets / "muscles" / "path_points.csv"
    row = line_of(pts, "SOL,1,shank")
    edit(pts, "SOL,2,foot,-0.18178,0,0.03355\n", "")
    err = load_error(assets)
    check(err, pts, row, "muscle", "'SOL'", "1 path point", "at least two")


def test_muscle_with_no_path_points(assets):
    pts = assets / "muscles" / "path_points.csv"
    csv = assets / "muscles" / "muscles.csv"
    edit(pts, "SOL,1,shank,-0.00244,0,0.28131\nSOL,2,foot,-0.18178,0,0.03355\n", "")
    err = load_error(assets)
    check(err, csv, line_of(csv, "SOL,"), "name", "'SOL'", "no path points", "at least two")


@pytest.mark.parametrize("key,old,new", [
    ("urdf", 'urdf = "urdf/jumper.urdf"', 'urdf = "urdf/jumpr.urdf"'),
    ("muscles", 'muscles = "muscles/muscles.csv"', 'muscles = "muscles/muscle.csv"'),
    ("path_points", 'path_points = "muscles/path_points.csv"',
     'path_points = "muscles/points.csv"'),
])
def test_model_file_points_at_missing_file(assets, key, old, new):
    toml = assets / "jumper.toml"
    row = line_of(toml, old)
    edit(toml, old, new)
    err = load_error(assets)
    check(err, toml, row, f"model.{key}", "missing file", new.split('"')[1])


def test_unknown_activation_equation(assets):
    toml = assets / "jumper.toml"
    row = line_of(toml, 'equation = "eq32"')
    edit(toml, 'equation = "eq32"', 'equation = "eq33"')
    err = load_error(assets)
    check(err, toml, row, "activation.equation", "'eq33'", '"eq31", "eq32"')


def test_bad_number_in_model_file(assets):
    toml = assets / "jumper.toml"
    row = line_of(toml, "stiffness_Nm_per_rad = 20000.0")
    edit(toml, "stiffness_Nm_per_rad = 20000.0", "stiffness_Nm_per_rad = -20000.0")
    err = load_error(assets)
    check(err, toml, row, "heel_spring.stiffness_Nm_per_rad", "-20000 N m/rad is outside its range",
          "(0, inf) N m/rad")


def test_error_is_a_musclesim_error(assets):
    edit(assets / "jumper.toml", 'equation = "eq32"', 'equation = "eq33"')
    err = load_error(assets)
    assert isinstance(err, ms.MusclesimError) and isinstance(err, ValueError)
