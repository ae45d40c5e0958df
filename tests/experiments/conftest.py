import pytest

from cssdf.experiments.mpc import run_mpc_experiment


@pytest.fixture(scope="session")
def planar_mpc_job(tmp_path_factory):
    """The folder of one small planar2 MPC job (runs 0 and 1 at H = 1, seed 3; no figures): the whole job
    that the resume, replay and perturbation tests compare with."""
    out = tmp_path_factory.mktemp("planar_mpc_job")
    run_mpc_experiment("planar2", runs=2, horizons=(1,), out=str(out), seed=3, only=(0, 1))
    return out
