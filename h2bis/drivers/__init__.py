"""The driver contract: protocols and value types of the platform, arm and force sensor, the
fault every driver raises, and the wire format of the board link. Implementations: the twin link
and the bridge in ``codels/drivers/``, the board emulator in ``sim/``."""
