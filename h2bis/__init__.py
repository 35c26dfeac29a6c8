"""The H2bis robot's shared parts, which components, codels and the twin import.

The contract, imported by every other part and importing none of them: ``ports`` (the port
types), ``drivers`` (the driver protocols, their value types and faults, the board link's wire
format), ``description`` (the URDF) and ``board`` (the blackboard, and where the twin put it).
Above the codels: ``report`` (the offline report of a run) and ``views`` (the robot as Foxglove
draws it). The layers are in docs/architecture.md.
"""
