"""ROS 2 parameter YAML files read without rclpy: flattening, node sections, merging."""

import textwrap

import pytest

from heli_msgs_py.params.param_file import (
    ParameterError,
    as_bool,
    as_choice,
    as_float,
    as_int,
    as_vector,
    check_unknown,
    load_parameter_file,
    merge_parameter_files,
)
from heli_msgs_py.params.ranges import NON_NEGATIVE_INT, POSITIVE, Range
from heli_msgs_py.params.stack_files import STACK_FILES, stack_file_paths


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_nested_dicts_flatten_to_dotted_names(tmp_path):
    p = _write(tmp_path, "a.yaml", """\
        /**:
          ros__parameters:
            top: 1
            group:
              k: 2.5
              sub:
                deep: [1.0, 2.0]
                name: abc
            flag: true
        """)
    params = load_parameter_file(p)
    assert params == {"top": 1, "group.k": 2.5, "group.sub.deep": [1.0, 2.0],
                      "group.sub.name": "abc",
                      "flag": True}


def test_node_specific_section_overrides_wildcard(tmp_path):
    # The node section comes first in the file: it must still win over /**.
    p = _write(tmp_path, "b.yaml", """\
        /sim_node:
          ros__parameters:
            a: 5
            plant:
              x: 10
        /**:
          ros__parameters:
            a: 1
            b: 2
            plant:
              x: 3
              y: 4
        /other_node:
          ros__parameters:
            b: 99
        """)
    assert load_parameter_file(p) == {"a": 1, "b": 2, "plant.x": 3, "plant.y": 4}
    expected = {"a": 5, "b": 2, "plant.x": 10, "plant.y": 4}
    assert load_parameter_file(p, "sim_node") == expected
    assert load_parameter_file(p, "/sim_node") == expected
    assert load_parameter_file(p, "other_node") == {"a": 1, "b": 99, "plant.x": 3, "plant.y": 4}


def test_node_section_without_leading_slash(tmp_path):
    p = _write(tmp_path, "c.yaml", """\
        /**:
          ros__parameters: {a: 1}
        ctl:
          ros__parameters: {a: 2}
        """)
    assert load_parameter_file(p, "ctl") == {"a": 2}


def test_only_node_section_requires_node_name(tmp_path):
    p = _write(tmp_path, "d.yaml", """\
        /ctl:
          ros__parameters: {a: 2}
        """)
    assert load_parameter_file(p, "ctl") == {"a": 2}
    with pytest.raises(ParameterError, match=r"no '/\*\*' section"):
        load_parameter_file(p)


def test_missing_ok_reads_a_file_of_other_nodes_sections_as_empty(tmp_path):
    p = _write(tmp_path, "e.yaml", """\
        /plant:
          ros__parameters: {a: 2}
        """)
    with pytest.raises(ParameterError, match="nor one for node 'ctl'"):
        load_parameter_file(p, "ctl")
    assert load_parameter_file(p, "ctl", missing_ok=True) == {}
    w = _write(tmp_path, "w.yaml", "/**:\n  ros__parameters: {a: 1, b: 1}\n")
    assert merge_parameter_files([w, p], "ctl", missing_ok=True) == {"a": 1, "b": 1}
    assert merge_parameter_files([w, p], "plant", missing_ok=True) == {"a": 2, "b": 1}
    with pytest.raises(ParameterError, match="cannot read"):   # unreadable is still refused
        load_parameter_file(tmp_path / "nope.yaml", "ctl", missing_ok=True)


def test_merge_later_files_win(tmp_path):
    a = _write(tmp_path, "a.yaml", "/**:\n  ros__parameters:\n    g: {x: 1, y: 2}\n")
    b = _write(tmp_path, "b.yaml", "/**:\n  ros__parameters:\n    g: {y: 20, z: 30}\n")
    assert merge_parameter_files([a, b]) == {"g.x": 1, "g.y": 20, "g.z": 30}
    assert merge_parameter_files([b, a]) == {"g.x": 1, "g.y": 2, "g.z": 30}


@pytest.mark.parametrize("text,words", [
    ("/**:\n  ros__parameters:\n    a: [1, 2\n", ["YAML syntax error"]),
    ("/**:\n  a: 1\n", ["ros__parameters"]),
    ("/**:\n  ros__parameters: 3\n", ["ros__parameters", "not a mapping"]),
    ("- 1\n- 2\n", ["mapping"]),
    ("", ["mapping"]),
])
def test_malformed_files(tmp_path, text, words):
    p = _write(tmp_path, "bad.yaml", text)
    with pytest.raises(ParameterError) as exc:
        load_parameter_file(p)
    msg = str(exc.value)
    assert str(p) in msg
    for w in words:
        assert w in msg


def test_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        load_parameter_file(tmp_path / "nope.yaml")


def test_exponent_notation_is_a_double_as_in_ros(tmp_path):
    """``1e-3`` loads as the double 0.001, as the nodes read it.

    ROS 2's ``--params-file`` loader (rcl_yaml_param_parser) reads ``1e-3`` as a
    DOUBLE (checked with rclpy 7.1.6: a node given this file reports
    Type.DOUBLE 0.001 and Type.DOUBLE_ARRAY [20.0, 150.0]). PyYAML's YAML 1.1
    resolver alone reads it as the string '1e-3', which the offline tools would
    refuse ("expected a number, got '1e-3'") in a file the nodes accept.
    """
    p = _write(tmp_path, "e.yaml", """\
        /**:
          ros__parameters:
            plant:
              integration_step_s: 1e-3
            gains: [2e1, 1.5E+2]
        """)
    params = load_parameter_file(p)
    assert params["plant.integration_step_s"] == 0.001
    assert isinstance(params["plant.integration_step_s"], float)
    assert params["gains"] == [20.0, 150.0]


# ---------------------------------------------------------------------------
# value checkers

def test_as_float():
    assert as_float("a", 3) == 3.0 and isinstance(as_float("a", 3), float)
    for bad, word in [("1.0", "number"), (True, "number"), (None, "number"),
                      (float("nan"), "finite"),
                      (float("inf"), "finite")]:
        with pytest.raises(ParameterError, match=word) as exc:
            as_float("my.param", bad)
        assert "my.param" in str(exc.value)
    with pytest.raises(ParameterError, match="> 0"):
        as_float("p", 0.0, positive=True)
    with pytest.raises(ParameterError, match=">= 0"):
        as_float("p", -1e-9, nonnegative=True)
    with pytest.raises(ParameterError, match="non-zero"):
        as_float("p", 0.0, nonzero=True)


def test_as_vector():
    assert as_vector("v", [1, 2.5], 2) == [1.0, 2.5]
    with pytest.raises(ParameterError, match="expected 2 values, got 3"):
        as_vector("v", [1, 2, 3], 2)
    with pytest.raises(ParameterError, match="list"):
        as_vector("v", 1.0, 2)
    with pytest.raises(ParameterError, match=r"v\[1\]"):
        as_vector("v", [1.0, -1.0], 2, positive=True)


def test_as_bool_int_choice_unknown():
    assert as_bool("b", False) is False
    with pytest.raises(ParameterError, match="true or false"):
        as_bool("b", "yes")
    assert as_int("i", 3, minimum=0) == 3
    for bad in (1.5, True, "3"):
        with pytest.raises(ParameterError, match="integer"):
            as_int("i", bad)
    with pytest.raises(ParameterError, match=">= 0"):
        as_int("i", -1, minimum=0)
    assert as_choice("c", "dobc", ["dobc", "bsmc"]) == "dobc"
    with pytest.raises(ParameterError, match="dobc, bsmc"):
        as_choice("c", "pid", ["dobc", "bsmc"])
    check_unknown({"a": 1}, ["a", "b"])
    with pytest.raises(ParameterError, match="unknown parameter.*zz"):
        check_unknown({"a": 1, "zz": 2}, ["a"])


def test_range_checks_and_words():
    assert POSITIVE.describe() == "> 0" and NON_NEGATIVE_INT.describe() == ">= 0"
    assert Range(0, 99, integer=True).describe() == "0 to 99"
    assert Range(maximum=1.0).describe() == "<= 1"
    assert POSITIVE.check("p", 2) == 2.0 and isinstance(POSITIVE.check("p", 2), float)
    assert NON_NEGATIVE_INT.check("seed", 0) == 0
    assert POSITIVE.problem(0.0) == "must be > 0" and POSITIVE.problem(1e-9) is None
    assert POSITIVE.problem(float("inf")) == "must be a finite number > 0"
    assert Range(0, 99).problem(99.5) == "must be 0 to 99"
    # The same words as the other checks: "parameter 'name': must be ..., got value".
    for allowed, value, words in [(POSITIVE, 0.0, "must be > 0, got 0.0"),
                                  (NON_NEGATIVE_INT, -1, "must be >= 0, got -1"),
                                  (NON_NEGATIVE_INT, 1.5, "expected an integer"),
                                  (POSITIVE, "fast", "expected a number"),
                                  (POSITIVE, float("nan"), "finite")]:
        with pytest.raises(ParameterError, match="parameter 'x.y'") as exc:
            allowed.check("x.y", value)
        assert words in str(exc.value)


def test_the_stack_files_are_found_in_their_packages():
    paths = stack_file_paths()
    assert [p.name for p in paths] == [name for _, name in STACK_FILES]
    assert [p.parent.parent.name for p in paths] == [package for package, _ in STACK_FILES]
    assert load_parameter_file(paths[1])["helicopter.mass_kg"] == 8.2
