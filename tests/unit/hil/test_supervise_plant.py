"""The plant with an external BMS in the loop: it obeys the BMS's limits, shows the BMS's SOC
beside its own, and holds zero torque while the BMS is faulty."""

import pytest

from bench.ecu.bms import BmsParams
from bench.ecu.faults import FaultSpec
from bench.hil.adapters import BatteryLimits, HilInputs, MotorActuals
from bench.hil.hil_plant import HilPlant
from bench.plant.model import Plant
from bench.plant.params import load_plant
from hil_rig import STEP_S, Rig


@pytest.fixture(scope="module")
def params():
    return load_plant("c30_electric")


def test_plant_obeys_bms_limits_and_reports_bms_soc(vchannel, params):
    with Rig(
        vchannel,
        ecus=("bms",),
        faults={"bms": [FaultSpec("silence", at_s=3.0, for_s=0.5)]},
        recover_s=0.5,
        params={"bms": BmsParams(max_discharge_kw=15.0, soc0_pct=70.0)},
    ) as rig:
        hp = HilPlant(Plant(params))
        p_max = 0.0
        safe_torque = []
        for _ in range(int(5.0 / STEP_S)):
            rig.sig = hp.signals()
            hin = rig.step()
            st = hp.step(STEP_S, 25.0, 200.0, 0.0, hin)  # the driver wants 90 km/h: full throttle
            if not hin.safe:
                p_max = max(p_max, st.v_batt_v * st.i_batt_a)
            elif rig.t > 3.0:
                safe_torque.append(st.t_motor_nm)
        # without the BMS the C30's own tables allow ~90 kW; the BMS allows 15 kW
        assert 10e3 < p_max <= 15e3 * 1.001
        assert safe_torque and all(t == 0.0 for t in safe_torque) and hp.safe_steps > 0
        assert rig.node.supervisor.state == 1  # recovered
        assert hin.bms_soc_pct == pytest.approx(70.0, abs=1.0)  # the BMS's own SOC, not the plant's 90 %
        assert st.soc == pytest.approx(params.battery.soc_initial, abs=0.02)


def test_zero_limits_mean_no_traction(params):
    hp = HilPlant(Plant(params))
    for _ in range(100):
        st = hp.step(0.01, 20.0, 100.0, 0.0, HilInputs(safe=False, battery_limits=BatteryLimits(0, 0, 0, 0)))
    assert st.t_motor_nm == 0.0 and st.i_batt_a == pytest.approx(0.0, abs=1e-9)


def test_external_inverter_torque_replaces_the_motor_model(params):
    hp = HilPlant(Plant(params), external_motor=True)
    hin = HilInputs(safe=False, motor=MotorActuals(torque_nm=50.0, speed_rpm=0.0, dc_current_a=12.0))
    st = hp.step(0.01, 20.0, 0.0, 0.0, hin)
    assert st.t_motor_nm == 50.0 and st.i_batt_a == pytest.approx(12.0)
    assert hp.signals().torque_req_nm > 50.0  # the driver asks the inverter for more (full throttle)
