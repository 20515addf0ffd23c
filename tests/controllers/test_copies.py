"""Copies of a controller compute exactly what the original computes; one controller serves one
run at a time, and a second thread's run of it is refused with what to do instead."""

from __future__ import annotations

import copy
import pickle
import threading

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.controllers import registry
from nftsmc_pin.exceptions import InvalidInputError
from nftsmc_pin.paper import PAPER_GAINS

COPIES = {
    "pickle": lambda c: pickle.loads(pickle.dumps(c)),
    "copy": copy.copy,
    "deepcopy": copy.deepcopy,
}


def configuration(model):
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    return pin.normalize(model, q)


def states(model, rng, count=6):
    """(q, v, q_ref, v_ref, a_ref) at random."""
    for _ in range(count):
        yield (configuration(model), rng.uniform(-1, 1, model.nv), configuration(model),
               rng.uniform(-1, 1, model.nv), rng.uniform(-1, 1, model.nv))


@pytest.mark.parametrize("how", sorted(COPIES))
@pytest.mark.parametrize("name", registry.LIBRARY_LAWS)
def test_a_copy_computes_what_the_original_computes(name, how, robot_model, rng):
    cls = registry.law_class(name)
    original = cls(robot_model, **PAPER_GAINS.get(name, {}), torque_limit=50.0)
    for state in list(states(robot_model, rng, 2)):  # the original has a history
        original.compute(*state)
    duplicate = COPIES[how](original)
    assert type(duplicate) is cls and duplicate is not original
    np.testing.assert_array_equal(duplicate.sliding_variable, original.sliding_variable)
    for state in states(robot_model, rng):
        expected = original.compute(*state).copy()
        got = duplicate.compute(*state)
        np.testing.assert_array_equal(got, expected)
        np.testing.assert_array_equal(duplicate.sliding_variable, original.sliding_variable)
        np.testing.assert_array_equal(duplicate.commanded_acceleration,
                                      original.commanded_acceleration)
    assert duplicate.calls == original.calls and duplicate.guard_hits == original.guard_hits


@pytest.mark.parametrize("how", sorted(COPIES))
def test_a_copy_is_independent_of_the_original(how, rng):
    model = nf.load_model(nf.example_robot_urdf("ur5"))
    original = nf.NFTSMC(model)
    duplicate = COPIES[how](original)
    first, second = states(model, rng, 2)
    tau_original = original.compute(*first).copy()
    duplicate.compute(*second)  # another state: the original's last call is untouched
    np.testing.assert_array_equal(original.compute(*first), tau_original)
    assert original.data is not duplicate.data
    assert not np.shares_memory(original._out, duplicate._out)
    assert np.shares_memory(duplicate._a_cmd, duplicate._out)  # its own views, rebuilt


def test_terms_of_a_copy_are_the_originals(rng):
    model = nf.load_model(nf.example_robot_urdf("ur5"))
    original = nf.NFTSMC(model)
    state = next(states(model, rng, 1))
    original.compute(*state)
    duplicate = copy.deepcopy(original)
    for a, b in zip(vars(original.terms()).values(), vars(duplicate.terms()).values(),
                    strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_controller_running_in_one_thread_is_refused_in_another():
    model = nf.load_model(nf.paper_urdf())
    controller = nf.SMC(model)
    started, release = threading.Event(), threading.Event()
    errors = []

    def progress(k, n):
        started.set()
        release.wait(10)

    def first():
        nf.simulate(model, controller, None, [0.1, 0.0], [0.0, 0.0], 0.2, 1e-3,
                    progress=progress)

    thread = threading.Thread(target=first)
    thread.start()
    try:
        assert started.wait(10)
        with pytest.raises(InvalidInputError, match="already running a simulation in another "
                                                    r"thread.*copy\.copy\(controller\)"):
            nf.simulate(model, controller, None, [0.1, 0.0], [0.0, 0.0], 0.1, 1e-3)
    except BaseException as exc:
        errors.append(exc)
    finally:
        release.set()
        thread.join()
    assert not errors, errors
    nf.simulate(model, controller, None, [0.1, 0.0], [0.0, 0.0], 0.1, 1e-3)  # free again


def test_threads_with_their_own_copies_give_the_serial_runs():
    model = nf.load_model(nf.paper_urdf())
    shared = nf.TSMC(model)
    reference = nf.SinusoidReference(amplitude=0.3, frequency=0.5)

    def run(controller):
        return nf.simulate(model, controller, reference, [0.1, -0.1], [0.0, 0.0], 0.3, 1e-3)

    serial = run(copy.copy(shared))
    results = [None] * 4

    def work(i):
        results[i] = run(copy.copy(shared))

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for result in results:
        np.testing.assert_array_equal(result.q, serial.q)
        np.testing.assert_array_equal(result.tau, serial.tau)


def test_a_run_inside_a_run_of_the_same_controller_is_refused():
    model = nf.load_model(nf.paper_urdf())
    controller = nf.SMC(model)
    inner = []

    def progress(k, n):
        if not inner:
            with pytest.raises(InvalidInputError, match="in this thread"):
                nf.simulate(model, controller, None, [0.0, 0.0], [0.0, 0.0], 0.01, 1e-3)
            inner.append(True)

    nf.simulate(model, controller, None, [0.1, 0.0], [0.0, 0.0], 0.05, 1e-3, progress=progress)
    assert inner
