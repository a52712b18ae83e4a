"""Every study has the protocol's shape (`mjcsd.studies.protocol.Study`): its specs are
`RunSpec`s, its run function pickles by reference (so worker processes and Dask can run it),
and the specs are those the study's own spec builder makes."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from mjcsd.studies.protocol import Study
from mjcsd.sweep import RunSpec


def _studies():
    from mjcsd.studies.cartpole import config as cartpole_config
    from mjcsd.studies.cartpole.study import CartPoleStudy
    from mjcsd.studies.quadrotor.config import FlightConfig, loe_specs
    from mjcsd.studies.quadrotor.sweep import LoeSweep
    from mjcsd.studies.real_craft.config import study_conditions, study_specs
    from mjcsd.studies.real_craft.study import RealCraftStudy
    from mjcsd.studies.vibration.config import VibrationCondition, vibration_specs
    from mjcsd.studies.vibration.study import VibrationStudy

    base = FlightConfig(duration_s=1.0)
    conditions = cartpole_config.destabilize_conditions([0.5, 1.0])
    crafts = study_conditions(["hover"], [0.0, 0.2], ["paper"], ["none", "mass"])
    vibration_base = VibrationCondition(duration_s=1.0)
    return [
        (CartPoleStudy(conditions, [0, 1], duration_s=1.0),
         cartpole_config.study_specs(conditions, [0, 1], duration_s=1.0, variant=cartpole_config.Variant())),
        (LoeSweep(out=Path("unused"), seeds=[0, 1], trajectories=["hover", "spiral"], lambdas=[1.0, 0.5], base=base),
         loe_specs(["hover", "spiral"], [1.0, 0.5], [0, 1], base=base)),
        (VibrationStudy(out=Path("unused"), seeds=[3], trajectories=["hover"], losses=[0.0, 0.2], scales=[0.0, 1.0],
                        gyro_filters=[False, True], base=vibration_base),
         vibration_specs(["hover"], [0.0, 0.2], [0.0, 1.0], [False, True], [3], base=vibration_base)),
        (RealCraftStudy(out=Path("unused"), seeds=[0, 1], conditions=crafts, damaged_rotor=3, duration_s=20.0),
         study_specs(crafts, [0, 1])),
    ]


@pytest.mark.parametrize("index", range(4))
def test_each_study_implements_the_protocol(index):
    study, expected = _studies()[index]
    assert isinstance(study, Study)
    specs = study.specs()
    assert specs and all(isinstance(spec, RunSpec) for spec in specs)
    assert [spec.key for spec in specs] == [spec.key for spec in expected]
    run = study.run_function()
    assert pickle.loads(pickle.dumps(run)) is run  # module level: a worker imports it by name
