"""The demo component: GenoM's tutorial, a point moving on a line."""

from codels.demo import codels as c
from genomz.model import Activity, Attribute, Codel, Component, ExceptionDecl, Field, Function, Port, Task

MOTIONS = ("GotoPosition", "MoveDistance")

_move = [
    Codel(c.move_step, states=["main"], yields=["pause::main", "ether"],
          reads=["ids.speed", "ids.goal"], writes=["ids.position", "port.Mobile", "output.position"]),
    Codel(c.stop_motion, states=["stop"], yields=["ether"],
          reads=["ids.position"], writes=["ids.goal", "port.Mobile"]),
]

component = Component(
    name="demo",
    doc="A point moving on a line at a settable speed (GenoM's tutorial component).",
    ids={
        "speed": Field(float, 0.1, "speed of motions, m/s"),
        "position": Field(float, 0.0, "current position, m"),
        "goal": Field(float, 0.0, "position being moved to, m"),
    },
    ports=[Port.out("Mobile", {"position": Field(float, doc="m"), "speed": Field(float, doc="m/s")},
                    doc="the point's position and signed speed")],
    tasks=[Task("motion", period_s=c.PERIOD_S,
                start=Codel(c.publish_initial, reads=["ids.position"], writes=["port.Mobile"]),
                doc="moves the point one step per period")],
    exceptions=[
        ExceptionDecl("bad_speed", doc="speed must be in (0, 1] m/s", speed=float),
        ExceptionDecl("out_of_range", doc="positions are limited to [-10, 10] m", position=float),
    ],
    services=[
        Attribute("SetSpeed", sets=["speed"], doc="Set the speed of motions, in (0, 1] m/s.",
                  validate=Codel(c.check_speed, reads=["input.speed"]), throws=["bad_speed"]),
        Attribute("GetSpeed", gets=["speed"], doc="The speed of motions, m/s."),
        Activity("GotoPosition", task="motion", doc="Move to an absolute position.",
                 inputs={"position": Field(float, doc="goal, m")},
                 outputs={"position": Field(float, doc="position reached, m")},
                 codels=[Codel(c.goto_start, yields=["pause::main"], reads=["input.position"],
                               writes=["ids.goal"]),
                         *_move],
                 throws=["out_of_range"], interrupts=MOTIONS),
        Activity("MoveDistance", task="motion", doc="Move by a signed distance.",
                 inputs={"distance": Field(float, doc="signed distance, m")},
                 outputs={"position": Field(float, doc="position reached, m")},
                 codels=[Codel(c.move_distance_start, yields=["pause::main"],
                               reads=["input.distance", "ids.position"], writes=["ids.goal"]),
                         *_move],
                 throws=["out_of_range"], interrupts=MOTIONS),
        Function("Stop", doc="Stop any motion where it is.",
                 codel=Codel(c.stop, reads=["ids.position"], writes=["ids.goal"]),
                 interrupts=MOTIONS),
    ],
).check()
