"""The plants and sensing: the Cosserat rod against closed forms, the sensing model's
noise and delay, a rod that blows up, and the plant:/sensing: sections of problem files."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flexopt.cli import main
from flexopt.errors import ConfigError, PlantError
from flexopt.robot import load_robot
from flexopt.sim import load_problem, problem_from_dict
from flexopt.sim.metrics import run_metrics
from flexopt.sim.plant import PlantSettings, SensingSettings, Sensor, make_plant
from flexopt.sim.simulator import BackboneSampler, Simulation

from scenes import short_scene

G = 9.81
NO_GRAVITY = PlantSettings(type="elastica", gravity=(0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def rod_compiled():
    """One rod stepped once: numba compiles PyElastica's kernels (~34 s in a fresh environment,
    cached on disk after) here, not inside the first test that times or counts steps."""
    robot = load_robot("stiff-flop-2")
    make_plant(robot, NO_GRAVITY, 0.01, BackboneSampler(robot), robot.initial_configuration()).step(
        robot.initial_configuration())


def _inside(robot, elongation: float, bends=()) -> np.ndarray:
    """A configuration with the base 10 mm inside the port (the ring holds nothing: the rigid
    shaft crosses it), modules at L0 (1 + elongation) with the given (theta_x, theta_y)."""
    layout = robot.layout
    q = robot.initial_configuration()
    q[layout.insertion] = 0.01
    q[layout.lengths] = robot.rest_length * (1 + elongation)
    for m, bend in enumerate(bends):
        q[layout.bending[m]] = bend
    return q


def _settle(robot, settings: PlantSettings, q: np.ndarray, start: np.ndarray, periods: int):
    plant = make_plant(robot, settings, 0.01, BackboneSampler(robot), start)
    for _ in range(periods):
        body = plant.step(q)
    return plant, body


@pytest.mark.slow
def test_rod_at_rest_is_the_pcc_body_without_gravity(rod_compiled):
    """Commanded from straight to a bent, stretched pose (rate-limited) and left to settle, the
    rod's backbone is the PCC body of the command: tip and every sample within 30 um (the
    notes' equilibrium: within 2 um; 3 s leave a few um of the damped approach)."""
    robot = load_robot("stiff-flop-2")
    q = _inside(robot, 0.5, [(0.6, -0.4), (-0.9, 0.5)])
    plant, body = _settle(robot, NO_GRAVITY, q, _inside(robot, 0.4), 300)
    pcc = BackboneSampler(robot)(q)
    assert np.linalg.norm(body.points[-1] - robot.point(q, 2.0)) < 30e-6
    assert np.abs(body.points - pcc.points).max() < 30e-6
    # the command really moved the body: 2 rad of bend at 2 rad/s takes the first 0.45 s
    assert np.linalg.norm(body.points[-1] - robot.point(_inside(robot, 0.4), 2.0)) > 0.03


@pytest.mark.parametrize("elongation, elements, low, high", [(0.0, None, 0.90, 0.97), (0.0, 9, 0.97, 1.05),
                                                             (0.4, None, 1.55, 1.80)])
@pytest.mark.slow
def test_sag_against_euler_bernoulli(rod_compiled, elongation, elements, low, high):
    """Straight body, base clamped, 1 g sideways: the tip's sag against a cantilever's
    w l^4 / (8 E I) with w = rho A g / e (the load per current length) and the current length l.
    At rest length the default rod (elements up to one radius long) sags 0.93 times Euler-
    Bernoulli's (coarse elements, the base clamped half an element in), and with 9 elements a
    module 1.01 times; stretched by e = 1.4 it sags 1.65 times more (the rod's bending stiffness
    falls as it stretches, about EI / e^2). README: Plants."""
    robot = load_robot("stiff-flop-2")
    q = _inside(robot, elongation)
    settings = dataclasses.replace(NO_GRAVITY, gravity=(0.0, G, 0.0), elements_per_module=elements)
    plant, body = _settle(robot, settings, q, q, 5)  # the plant settles under gravity as it starts
    e = 1 + elongation
    area, inertia = np.pi * robot.radius ** 2, np.pi * robot.radius ** 4 / 4
    length = robot.n_modules * robot.rest_length * e
    beam = settings.density * area / e * G * length ** 4 / (8 * settings.youngs_modulus * inertia)
    sag = body.points[-1][1] - robot.point(q, 2.0)[1]
    assert low < sag / beam < high
    assert np.abs(plant.rod.velocity_collection).max() < 1e-3  # at rest


def _tip_readings(settings: SensingSettings, count: int):
    """(robot, q0, tip errors (count, 3) m): the PCC tip of ``count`` readings of one still
    stiff-flop-2 body at q0, against its true tip."""
    robot = load_robot("stiff-flop-2")
    sampler = BackboneSampler(robot)
    q0 = _inside(robot, 0.4, [(0.3, 0.1), (-0.2, 0.4)])
    sensor = Sensor(robot, settings, sampler)
    body = sampler(q0)
    sensor.reset(body, q0)
    tips = np.array([robot.point(sensor.measure(body, q0), 2.0) for _ in range(count)])
    return robot, q0, tips - robot.point(q0, 2.0)


def test_trackers_noise_is_the_measured_std_and_delay_is_whole_periods():
    """Trackers at the M module ends determine the 3 M module coordinates exactly: the fitted
    PCC body passes through the noisy module ends, so its tip scatters with the sensing noise's
    standard deviation; a delay of d periods hands back the reading of d periods earlier."""
    robot, q0, error = _tip_readings(SensingSettings(type="trackers", noise=1e-3, delay=0, seed=4), 400)
    sampler = BackboneSampler(robot)
    assert np.all(np.abs(error.std(axis=0) / 1e-3 - 1) < 0.12)
    assert np.all(np.abs(error.mean(axis=0)) < 4 * 1e-3 / np.sqrt(len(error)))

    delayed = Sensor(robot, SensingSettings(type="shape", noise=0.0, delay=2), sampler)
    qs = [q0.copy() for _ in range(4)]
    for k, q in enumerate(qs):
        q[robot.layout.bending[1, 0]] += 0.05 * k
    assert np.allclose(delayed.reset(sampler(qs[0]), qs[0]), qs[0], atol=1e-9)
    got = [delayed.measure(sampler(q), q) for q in qs[1:]]
    for measured, expected in zip(got, [qs[0], qs[0], qs[1]]):
        assert np.allclose(measured, expected, atol=1e-9)


def test_shape_sensing_noise_is_averaged_over_the_backbone():
    """Shape sensing fits 3 M coordinates to every backbone sample: the fitted tip scatters less
    than one measured point (sqrt(3) sigma in 3-D; measured 1.1 sigma at the tip, which the fit
    extrapolates to), but it does scatter."""
    spread = np.linalg.norm(_tip_readings(SensingSettings(type="shape", noise=1e-3, delay=0, seed=1), 100)[2],
                            axis=1)
    assert 0.5e-3 < np.sqrt(np.mean(spread ** 2)) < np.sqrt(3) * 1e-3


@pytest.mark.slow
def test_a_rod_that_blows_up_stops_the_run_before_the_controller_sees_it(rod_compiled, monkeypatch):
    """A NaN in the rod (injected into one node's velocity) ends the run with a PlantError saying
    when and what to change; every q the controller received was finite."""
    problem = problem_from_dict(short_scene("nan", 0.04, (0.6, 0.6, 0.6, 0.4), 2)).with_plant(NO_GRAVITY)
    sim = Simulation(problem, "pinv")
    seen = []
    step = sim.ctrl.step
    monkeypatch.setattr(sim.ctrl, "step", lambda q, v, dt, **command: seen.append(q.copy()) or step(q, v, dt, **command))
    for _ in range(3):
        sim.step()
    sim.plant.rod.velocity_collection[0, 5] = np.nan
    with pytest.raises(PlantError, match=r"^elastica plant: the rod blew up \(NaN\) at t = 0\.080 s; lower "
                                         r"plant\.actuator_bending_rate") as info:
        sim.step()
    assert "\n" not in str(info.value)
    assert len(seen) == 4 and np.isfinite(np.array(seen)).all()
    assert sim.steps == 3  # the bad step recorded nothing


@pytest.mark.slow
def test_cli_plant_error_is_one_line(rod_compiled, tmp_path, capsys, monkeypatch):
    """flexopt run with a rod that blows up exits with status 2 and one line on stderr."""
    from flexopt.sim.plant import rod

    monkeypatch.setattr(rod, "BLOW_UP_SPEED", 0.0)  # any motion counts as a blow-up
    path = tmp_path / "p.yaml"
    import yaml

    path.write_text(yaml.safe_dump(short_scene("nan", 0.04, (0.6, 0.6, 0.6, 0.4), 2)))
    assert main(["run", str(path), "--plant", "elastica", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexopt: error: elastica plant: the rod blew up (a node at ") and err.count("\n") == 1


SCENE = short_scene("plant", 0.04, (0.6, 0.6, 0.6, 0.4), 2)


@pytest.mark.parametrize("section, value, message", [
    ("plant", {"type": "rod"}, "p: plant.type must be one of kinematic, elastica, got 'rod'"),
    ("plant", {"densty": 1000}, "p: plant.densty: unknown key; did you mean density?"),
    ("plant", {"youngs_modulus": -1}, "p: plant.youngs_modulus must be > 0, got -1"),
    ("plant", {"gravity": [0, 9.81]}, "p: plant.gravity must be a list of 3 numbers, got [0, 9.81]"),
    ("plant", {"elements_per_module": 1}, "p: plant.elements_per_module must be >= 2, got 1"),
    ("plant", [1], "p: plant must be a mapping, got [1]"),
    ("sensing", {"type": "camera"}, "p: sensing.type must be one of exact, shape, trackers, got 'camera'"),
    ("sensing", {"noise": -0.001}, "p: sensing.noise must be >= 0, got -0.001"),
    ("sensing", {"delay": 0.5}, "p: sensing.delay must be an integer, got 0.5"),
    ("sensing", {"dealy": 1}, "p: sensing.dealy: unknown key; did you mean delay?"),
    ("sensing", {"type": "exact", "noise": 0.001}, "p: sensing.noise applies to measured positions"),
])
def test_bad_plant_and_sensing_sections_are_one_line_errors(section, value, message):
    with pytest.raises(ConfigError) as info:
        problem_from_dict({**SCENE, section: value}, source="p")
    assert str(info.value).startswith(message) and "\n" not in str(info.value)


def test_exact_sensing_needs_the_kinematic_plant():
    with pytest.raises(ConfigError, match="^p: sensing.type exact needs the kinematic plant"):
        problem_from_dict({**SCENE, "plant": {"type": "elastica"}, "sensing": {"type": "exact"}}, source="p")


def test_cli_plant_set_is_checked(capsys):
    assert main(["run", "insertion", "--plant", "elastica", "--plant-set", "damping_rate=-2"]) == 2
    assert capsys.readouterr().err == "flexopt: error: --plant-set: plant.damping_rate must be > 0, got -2\n"


@pytest.mark.parametrize("old, new", [("damping", "damping_rate"), ("bending_rate", "actuator_bending_rate")])
def test_a_renamed_plant_key_names_its_new_name(old, new):
    """The plant's damping rate and actuator rate do not share the controller's names (a weight
    and a step bound): the old keys are refused in one line naming the new one."""
    with pytest.raises(ConfigError) as info:
        problem_from_dict({**SCENE, "plant": {old: 1.0}}, source="p")
    assert str(info.value) == f"p: plant.{old}: renamed; use plant.{new}"


def test_the_default_plant_reads_q_exactly_and_has_no_model_error():
    """Without plant and sensing sections a run is today's: the controller receives the command
    itself and the model error is 0."""
    problem = load_problem("insertion")
    assert problem.plant.type == "kinematic" and problem.sensing_settings().type == "exact"
    record = Simulation(problem_from_dict(SCENE), "pinv").run()
    assert np.array_equal(record.arrays["q_measured"], record.arrays["q"])
    assert not record.arrays["model_error"].any()


@pytest.mark.slow
def test_without_gravity_and_noise_the_rod_gives_the_kinematic_figures(rod_compiled):
    """The short scene (in, explore, random motions, cut, retract) with qp on the rod plant
    without gravity, noise or delay: its smallest and mean clearance within 1 mm of the kinematic
    plant's (measured 0.05 and 0.13 mm), the same collision steps (none), and a model error that
    is real but small (the damped rod lags its command a little: measured 0.22 mm at most).
    README: Plants, the same on insertion."""
    problem = problem_from_dict(SCENE)
    kinematic = run_metrics(Simulation(problem, "qp").run())
    rod = run_metrics(Simulation(problem.with_plant(NO_GRAVITY, SensingSettings(noise=0.0, delay=0)), "qp").run())
    assert rod["steps"] == kinematic["steps"]
    assert abs(rod["min_clearance"] - kinematic["min_clearance"]) < 1e-3
    assert abs(rod["mean_clearance"] - kinematic["mean_clearance"]) < 1e-3
    assert rod["collision_steps"] == kinematic["collision_steps"]
    assert 0 < rod["model_error"]["max"] < 1e-3


@pytest.mark.slow
def test_a_rod_run_is_not_resumed_from_a_checkpoint(rod_compiled, tmp_path):
    """Checkpoints hold no rod or sensor state: resuming such a run is refused in one line."""
    from flexopt.sim.checkpoint import resume, save_checkpoint

    problem = problem_from_dict(SCENE).with_plant(NO_GRAVITY)
    sim = Simulation(problem, "pinv")
    sim.step()
    save_checkpoint(sim, tmp_path / "checkpoint.npz")
    with pytest.raises(ConfigError, match="a run on the elastica plant with shape sensing cannot be resumed"):
        resume(tmp_path / "checkpoint.npz", problem, "pinv")
