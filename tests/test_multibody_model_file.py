"""The model-file loader: a valid file becomes a Model; every defect is refused
with one ModelFileError that names the file and the key."""

from pathlib import Path

import pytest

from cosim.multibody import ModelFileError, load_model

PENDULUM = (Path(__file__).parent / "models_mbs" / "pendulum.toml").read_text()

TWO_BODIES = """
[[bodies]]
name = "a"
mass = 1.0
com = [1.0, 0.0, 0.0]
inertia = [0.1, 0.1, 0.1, 0.0, 0.0, 0.0]

[[bodies]]
name = "b"
mass = 1.0
com = [2.0, 0.0, 0.0]
inertia = [0.1, 0.1, 0.1, 0.0, 0.0, 0.0]

[[joints]]
name = "ja"
type = "revolute"
parent = "PARENT_A"
child = "a"
point = [0.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]

[[joints]]
name = "jb"
type = "revolute"
parent = "a"
child = "b"
point = [1.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
"""


def write(tmp_path, text, name="machine.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def refused(tmp_path, text, key_fragment, message_fragment):
    path = write(tmp_path, text)
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    message = str(info.value)
    assert str(path) in message
    assert key_fragment in info.value.key, (info.value.key, message)
    assert message_fragment in message, message
    return message


def test_valid_file_and_optional_cosim_table_kept_raw(tmp_path):
    text = PENDULUM + '\n[cosim]\nfmu = "x.fmu"\n[[cosim.actuators]]\nactuator = "lift"\n'
    model = load_model(write(tmp_path, text))
    assert model.extra == {"cosim": {"fmu": "x.fmu", "actuators": [{"actuator": "lift"}]}}
    assert model.coordinate_names == ["swing"]


def test_unknown_keys(tmp_path):
    refused(tmp_path, PENDULUM + "\n[solver]\nx = 1\n", "solver", "unknown key")
    refused(tmp_path, PENDULUM.replace("mass = 1.0", 'mass = 1.0\ncolour = "red"'), "bodies[0].colour", "unknown key")
    refused(
        tmp_path, PENDULUM.replace("initial = 0.01", "initial = 0.01\nlimit = 1.0"), "joints[0].limit", "unknown key"
    )


def test_parent_that_does_not_exist(tmp_path):
    refused(tmp_path, TWO_BODIES.replace("PARENT_A", "pillar"), "joints[0].parent", "no body named 'pillar'")


def test_cycle_in_the_tree(tmp_path):
    refused(tmp_path, TWO_BODIES.replace("PARENT_A", "b"), "joints", "cycle")


def test_negative_mass(tmp_path):
    refused(tmp_path, PENDULUM.replace("mass = 1.0", "mass = -1.0"), "bodies[0].mass", "must be > 0")


def test_inertia_not_positive_definite(tmp_path):
    refused(
        tmp_path,
        PENDULUM.replace("inertia = [1e-6, 1e-6, 1e-6, 0.0, 0.0, 0.0]", "inertia = [1.0, 1.0, 1.0, 2.0, 0.0, 0.0]"),
        "bodies[0].inertia",
        "positive definite",
    )
    refused(
        tmp_path,
        PENDULUM.replace("inertia = [1e-6, 1e-6, 1e-6, 0.0, 0.0, 0.0]", "inertia = [0.1, 0.1, 1.0, 0.0, 0.0, 0.0]"),
        "bodies[0].inertia",
        "I1 + I2 >= I3",
    )


def test_unknown_marker_in_a_force_element(tmp_path):
    text = PENDULUM + '\n[[spring_dampers]]\nname = "s"\nfrom = "bob_centre"\nto = "hook"\nstiffness = 1.0\n'
    refused(tmp_path, text, "spring_dampers[0].to", "no marker named 'hook'")
    text = PENDULUM + (
        '\n[[actuators]]\nname = "cyl"\nfrom = "nowhere"\nto = "bob_centre"\nclosed_length = 0.5\nstroke = 0.5\n'
    )
    refused(tmp_path, text, "actuators[0].from", "no marker named 'nowhere'")


def test_other_defects(tmp_path):
    refused(tmp_path, PENDULUM.replace('type = "revolute"', 'type = "ball"'), "joints[0].type", "'ball' is not allowed")
    refused(
        tmp_path, PENDULUM.replace("axis = [0.0, 0.0, 1.0]", "axis = [0.0, 0.0, 0.0]"), "joints[0].axis", "non-zero"
    )
    refused(
        tmp_path, PENDULUM.replace("com = [0.0, -1.0, 0.0]", "com = [0.0, -1.0]"), "bodies[0].com", "3 finite numbers"
    )
    refused(
        tmp_path,
        PENDULUM + '\n[[bodies]]\nname = "loose"\nmass = 1.0\ncom = [0.0, 0.0, 0.0]\n'
        "inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n",
        "bodies[1]",
        "no inboard joint",
    )
    refused(
        tmp_path,
        PENDULUM
        + (
            '\n[[actuators]]\nname = "cyl"\nfrom = "bob_centre"\nto = "bob_centre"\nclosed_length = 0.5\nstroke = 0.5\n'
        ),
        "actuators[0]",
        "outside",
    )
    refused(tmp_path, "[model\n", "", "not valid TOML")


def test_kernel_build_without_a_compiler_says_what_to_install(tmp_path):
    """First use with no C compiler: one clear KernelBuildError (run in a fresh process with an
    empty cache, so the build is really attempted)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, HYDROCOSIM_CACHE=str(tmp_path / "cache"), CC=str(tmp_path / "no-such-cc"))
    code = (
        "from cosim.multibody import KernelBuildError\n"
        "from cosim.multibody._build import load_kernel\n"
        "try:\n    load_kernel()\nexcept KernelBuildError as e:\n    print('REFUSED', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert "REFUSED" in out.stdout, out.stdout + out.stderr
    assert "C compiler" in out.stdout


def test_loop_closure_settings_belong_to_the_machine(tmp_path):
    """[loop_closure] sets the Simulator's penalty defaults; an explicit argument wins.
    The effect is observable: the Baumgarte frequency omega sets how fast a violated
    distance constraint relaxes (Phi'' + 2 xi omega Phi' + omega^2 Phi = 0 in the limit
    of a large alpha), so the run with the file's larger omega closes the gap sooner."""
    from cosim.multibody import Simulator

    four_bar = (Path(__file__).parent / "models_mbs" / "four_bar.toml").read_text()
    assert load_model(write(tmp_path, four_bar, "default.toml")).loop_closure == {
        "alpha": 1e7,
        "omega": 10.0,
        "xi": 1.0,
        "al_iterations": 5,
    }
    path = write(tmp_path, four_bar + "\n[loop_closure]\nalpha = 1e9\nomega = 40.0\nal_iterations = 3\n", "tuned.toml")
    model = load_model(path)
    assert model.loop_closure == {"alpha": 1e9, "omega": 40.0, "xi": 1.0, "al_iterations": 3}

    def gap_after(sim, t_end=0.2, h=1e-4):
        z = model.initial_z.copy()
        z[0] += 0.05  # crank moved off the closed pose: the loop is open by some mm
        sim.set_state(z, model.initial_zd * 0.0)
        for _ in range(int(round(t_end / h))):
            sim.step_rk4(h)
        return sim.constraint_violation()

    fast = Simulator(model)  # omega = 40 from the file
    slow = Simulator(model, omega=10.0)  # the argument overrides the file
    assert gap_after(fast) < gap_after(slow)

    refused(tmp_path, PENDULUM + "\n[loop_closure]\nalpha = -1.0\n", "loop_closure.alpha", "must be > 0")
    refused(tmp_path, PENDULUM + "\n[loop_closure]\nbeta = 1.0\n", "loop_closure.beta", "unknown key")
    refused(
        tmp_path, PENDULUM + "\n[loop_closure]\nal_iterations = 2.5\n", "loop_closure.al_iterations", "whole number"
    )
