"""The force component: H2bis's wrist F/T sensor, as the pen's wrench on the world at 100 Hz.

Drivers: slot ``sensor``, kind ``twin`` (the twin component's ``ft_raw`` port; the default) or
``bridge`` (the VxWorks-era board: settings ``host``, ``port``, ``reply_timeout_s``,
``silence_timeout_s``). Tool mass and centre of mass default to the URDF's.
"""

from codels.force import codels as c
from codels.drivers import bridge, twin_link
from h2bis.drivers.force_sensor import ForceSensorDriver
from h2bis.ports import FT_RAW, JOINT_STATE, ODOMETRY, VEC3, VEC6, WRENCH
from genomz.model import Activity, Attribute, Codel, Component, Driver, ExceptionDecl, Field, Port, Task
from genomz.types import Bool, Float, Int

# From the URDF (h2bis/description/h2bis.urdf: the links past the sensor); tests/components/test_declarations.py
# checks them against the model.
TOOL_MASS_KG = 0.4
TOOL_COM_M = [0.0, 0.0, 0.033749999999999995]
PEN_OFFSET_M = [0.0, 0.0, 0.15]
_BIAS = ["bias_force_n", "bias_torque_nm"]
_TOOL = ["tool_mass_kg", "tool_com_m"]

component = Component(
    name="force",
    doc="H2bis's wrist F/T sensor at 100 Hz: bias removal, tool-weight compensation, low-pass "
        "filter; the wrench the pen exerts on the world, at the pen tip, in the world frame.",
    ids={
        "cutoff_hz": Field(Float(minimum=0.1, maximum=50.0), 15.0, "low-pass cut-off, Hz (≤ Nyquist)"),
        "bias_force_n": Field(VEC3, [0.0] * 3, "sensor force bias, sensor frame, N"),
        "bias_torque_nm": Field(VEC3, [0.0] * 3, "sensor torque bias, sensor frame, N·m"),
        "tool_mass_kg": Field(Float(minimum=0.0), TOOL_MASS_KG, "mass past the sensor, kg"),
        "tool_com_m": Field(VEC3, TOOL_COM_M, "its centre of mass, sensor frame, m"),
        "pen_offset_m": Field(VEC3, PEN_OFFSET_M, "pen tip in the sensor frame, m"),
        "ft_stamp_s": Field(float, -1.0, "stamp of the last raw sample used (< 0: none yet), s"),
        "unbiased": Field(VEC6, [0.0] * 6, "last sample minus the tool weight, sensor frame"),
        "filtered": Field(VEC6, [0.0] * 6, "filtered contact wrench, sensor frame"),
        "samples": Field(Int(minimum=0), 0, "samples filtered since start or the last calibration"),
        "at_rest": Field(Bool(), False, "whether the arm and the platform were still at the last sample"),
        "driver_faults": Field(Int(minimum=0), 0, "driver calls that failed"),
    },
    ports=[
        Port.in_("ft_raw", FT_RAW, doc="read by the twin driver"),
        Port.in_("joint_state", JOINT_STATE, doc="the arm's pose, for the tool weight"),
        Port.in_("odometry", ODOMETRY, doc="the platform heading, for the world frame"),
        Port.out("wrench", WRENCH, doc="force and torque the pen exerts, at the pen tip, world frame"),
    ],
    drivers={"sensor": Driver(ForceSensorDriver, {"twin": twin_link.force_sensor, "bridge": bridge.force_sensor},
                              default="twin", doc="the wrist F/T sensor")},
    tasks=[Task("sensor", period_s=c.PERIOD_S, doc="acquisition and processing of each new sample",
                cycle=Codel(c.acquire,
                            reads=["driver.sensor", "port.joint_state", "port.odometry", "ids.tool_mass_kg",
                                   "ids.tool_com_m", "ids.bias_force_n", "ids.bias_torque_nm",
                                   "ids.cutoff_hz", "ids.pen_offset_m"],
                            writes=["port.wrench", "ids.ft_stamp_s", "ids.unbiased", "ids.filtered",
                                    "ids.samples", "ids.at_rest", "ids.driver_faults"]))],
    exceptions=[
        ExceptionDecl("moving", doc="the arm or the platform moved during Calibrate"),
        ExceptionDecl("no_samples", doc="no F/T sample with a known arm pose came during Calibrate"),
    ],
    services=[
        Activity("Calibrate", task="sensor",
                 doc="Measure the bias: average the weight-compensated samples for a while, arm and "
                     "platform at rest, pen free of contact.",
                 inputs={"duration_s": Field(Float(minimum=0.01, maximum=60.0), 0.5, "averaging time, s")},
                 outputs={"bias_force_n": Field(VEC3, doc="N"), "bias_torque_nm": Field(VEC3, doc="N·m"),
                          "samples": Field(int, doc="samples averaged")},
                 locals={"end_s": float, "sums": Field(VEC6, [0.0] * 6), "count": int, "last_sample": int},
                 codels=[Codel(c.calibrate_start, yields=["pause::collect"],
                               reads=["input.duration_s", "ids.samples"],
                               writes=["local.end_s", "local.sums", "local.count", "local.last_sample"]),
                         Codel(c.calibrate_collect, states=["collect"], yields=["pause::collect", "ether"],
                               reads=["ids.at_rest", "ids.unbiased", "local.end_s"],
                               writes=["ids.samples", "ids.bias_force_n", "ids.bias_torque_nm", "local.sums",
                                       "local.count", "local.last_sample", "output.bias_force_n",
                                       "output.bias_torque_nm", "output.samples"])],
                 throws=["moving", "no_samples"], interrupts=("Calibrate",)),
        Attribute("SetBias", sets=_BIAS, doc="Set the sensor bias (sensor frame), N and N·m."),
        Attribute("GetBias", gets=_BIAS, doc="The sensor bias (sensor frame), N and N·m."),
        Attribute("SetFilter", sets=["cutoff_hz"], doc="Set the low-pass cut-off, Hz."),
        Attribute("GetFilter", gets=["cutoff_hz"], doc="The low-pass cut-off, Hz."),
        Attribute("SetTool", sets=_TOOL, doc="Set the tool's mass (kg) and centre of mass (sensor frame, m)."),
        Attribute("GetTool", gets=_TOOL, doc="The tool's mass (kg) and centre of mass (sensor frame, m)."),
    ],
).check()
