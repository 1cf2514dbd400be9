"""One C++ spec per concept (quadcap.specs): the simulation, the replay and the epsilon Monte Carlo
hold the same `Actuation`, the simulation and the replay the same `AssessmentSettings`, built by
one function each and validated once; `Plan` carries the facet table. The invariants are checked
bit for bit but machine-independently: the same assessment driven by the simulation loop and by
the replay gives identical rows (benchmarks/digests.py compares whole runs before and after a
change on one machine)."""

from __future__ import annotations

import numpy as np
import pytest
from quadcap import _core, recovery, specs
from quadcap.config import MAX_ROTORS, parse_config
from quadcap.epsilon import trial_problem
from quadcap.replay import build_spec as replay_spec
from quadcap.scenario import build_spec as scenario_spec
from quadcap.scenario import plan, simulate
from quadcap.schema import packaged_config, read_yaml


def config(name: str, duration: float, **sections):
    data = read_yaml(packaged_config(name))
    data["sim"]["duration"] = duration
    data.update(sections)
    return parse_config(data)


@pytest.fixture(scope="module")
def hexa_plan():
    faults = [{"rotor": 2, "step": {"at": 0.3, "to": 0.6}}]
    return plan(config("hexa-scenario", 0.8, faults=faults))


def settings_fields(s) -> dict:
    return {
        "process": np.asarray(s.ekf.process),
        "fault": np.asarray(s.ekf.fault),
        "measurement": np.asarray(s.ekf.measurement),
        "initial": np.asarray(s.ekf.initial),
        "guard": s.guard_fraction,
        "tie_break": s.tie_break,
        "family": s.fit.family,
        "coefficients": np.asarray(s.fit.coefficients),
        "grid": list(s.fit.grid),
        "values": list(s.fit.values),
        "epsilon": s.epsilon,
        "from_exact": s.capability_from_exact,
    }


def assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key


@pytest.mark.parametrize("name", ["paper", "hexa-scenario", "rflymad-hil"])
def test_every_run_holds_the_same_actuation(name):
    p = plan(config(name, 0.1))
    af = p.config.airframe
    problem, _, _ = trial_problem(p.config, rho=1.0)
    for actuation in (
        scenario_spec(p).actuation,
        replay_spec(p, 0.02).actuation,
        problem.spec().actuation,
    ):
        assert np.array_equal(actuation.B_f, af.B_f)
        assert np.array_equal(actuation.f_min, af.f_min)
        assert np.array_equal(actuation.f_max, af.f_max)
        body = actuation.body
        assert (body.mass, body.gravity, tuple(body.inertia)) == (
            af.mass,
            af.gravity,
            tuple(af.inertia),
        )


def test_simulation_and_replay_share_the_assessment_settings(hexa_plan):
    p = hexa_plan
    dt = p.config.sim.dt
    simulated = scenario_spec(p).assessment
    replayed = replay_spec(p, dt).assessment
    assert_same(settings_fields(simulated), settings_fields(replayed))
    assert simulated.margin is p.margin and replayed.margin is p.margin


@pytest.mark.parametrize("tuning", ["spectral", "per_step"])
def test_per_step_tuning_is_one_rule(paper, tuning):
    c = paper(estimator={"tuning": tuning})
    dt = c.sim.dt
    q, r_d = specs.per_step_tuning(c, dt)
    scale = dt if tuning == "spectral" else 1.0  # at the scenario's own step
    assert np.array_equal(q, c.estimator.q * scale)
    assert np.array_equal(r_d, c.estimator.r_d * scale)
    # At a log's step: the same density.
    q_log, _ = specs.per_step_tuning(c, 4 * dt)
    assert np.allclose(q_log, 4 * q, rtol=1e-15)


def test_replay_of_the_simulated_measurements_repeats_the_simulation(hexa_plan):
    """The replay's causal pass, given the simulation's own measurements, commands and reference,
    computes the simulation's estimate, k_hat, rho_hat and P bit for bit: one FaultAssessment
    built from one AssessmentSettings (with d the paper's random walk and P in the raw-state
    norm, as the simulation has them: follow_commands off, state_scale ones)."""
    p = hexa_plan
    c = p.config
    run = simulate(p, seed=3)
    r = run.result
    x, noise = np.asarray(r.x), np.asarray(r.measurement_noise)
    measured = np.vstack([c.sim.initial_state, x[1:] + noise[:-1]])
    reference = np.zeros((len(x), 8))
    reference[:, 2], reference[:, 3] = c.controller.psi_ref, c.controller.h_ref
    spec = replay_spec(p, c.sim.dt)
    spec.smooth, spec.follow_commands = False, False
    spec.assessment.state_scale = np.ones(8)
    replayed = _core.run_replay(spec, measured, np.asarray(r.f_c), reference)
    for name in ("x_hat", "d_hat", "k_hat", "capability", "rho_fit", "rho_exact"):
        assert np.array_equal(getattr(replayed, name), getattr(r, name), equal_nan=True), name
    assert np.isfinite(np.asarray(r.rho_exact)).all()
    assert np.asarray(r.k_hat)[-1, 1] < 0.9  # the fault was seen


def test_plan_carries_the_facet_table(hexa_plan, monkeypatch):
    def no_lookup(*args):
        raise AssertionError("simulate looked the facet table up again")

    monkeypatch.setattr(recovery, "facet_table", no_lookup)
    run = simulate(hexa_plan, seed=1)
    assert np.isfinite(np.asarray(run.result.rho_exact)).all()


def test_rotor_limit_lives_in_the_core():
    assert MAX_ROTORS == _core.MAX_ROTORS == specs.MAX_ROTORS
    a = _core.Actuation()
    m = MAX_ROTORS + 1
    a.B_f, a.f_min, a.f_max = np.ones((4, m)), np.zeros(m), np.ones(m)
    with pytest.raises(ValueError, match=f"B_f: expected 4 to {MAX_ROTORS} rotors"):
        a.validate()


def test_each_concept_validates_once_for_every_spec(hexa_plan):
    p = hexa_plan
    for spec in (scenario_spec(p), replay_spec(p, 0.02)):
        spec.validate()
        spec.assessment.epsilon = 0.0
        with pytest.raises(ValueError, match="epsilon: must be > 0"):
            spec.validate()
        spec.assessment.epsilon = 1.0
        spec.actuation.body.mass = 0.0
        with pytest.raises(ValueError, match="body: mass and inertia must be > 0"):
            spec.validate()
    problem, _, _ = trial_problem(p.config, rho=1.0)
    spec = problem.spec()
    spec.actuation.f_max = np.ones(2)
    with pytest.raises(ValueError, match="f_min, f_max: expected one entry per rotor"):
        spec.validate()
    settings = specs.assessment_settings(p, 0.001)
    settings.margin = None
    with pytest.raises(ValueError, match="margin: P from the exact margin needs a facet table"):
        settings.validate(6)


def controller_fields(c) -> dict:
    return {
        "type": c.type,
        "kp": np.asarray(c.gains.kp),
        "kd": np.asarray(c.gains.kd),
        "lqr_gain": np.asarray(c.lqr_gain),
        "reference": (c.reference.h, c.reference.psi),
    }


@pytest.mark.parametrize("law", ["pd", "lqr"])
def test_simulation_and_epsilon_share_the_controller(law):
    """One ControllerSpec, built by specs.hover_controller: the simulation's and epsilon's are
    the same, its law is pd_control or lqr_control, and each run validates it."""
    p = plan(config("paper", 0.1, controller={"type": law}))
    problem, _, _ = trial_problem(p.config, rho=1.0)
    simulated, trials = scenario_spec(p), problem.spec()
    assert_same(controller_fields(simulated.controller), controller_fields(trials.controller))
    c = simulated.controller
    body = simulated.actuation.body
    x = np.array([0.1, -0.2, 0.3, 9.0, 0.01, 0.02, -0.03, 0.5])
    expected = (
        _core.lqr_control(body, c.lqr_gain, c.reference, x)
        if law == "lqr"
        else _core.pd_control(body, c.gains, c.reference, x)
    )
    assert np.array_equal(c.control(body, x), expected)
    for spec in (simulated, trials):
        spec.validate()
        spec.controller.reference.h = float("nan")
        with pytest.raises(ValueError, match=r"controller\.reference: must be finite"):
            spec.validate()
