"""The measurement record: time, deflection channels and their metadata.

A :class:`Record` is what :func:`trackid.io.read_record` returns for every
supported file format, in SI units, with what reading did to the data written
down in :attr:`Record.notes` (in the manner of ObsPy's ``Trace.stats``).
"""
from dataclasses import dataclass, field, replace

import numpy as np


class RecordError(ValueError):
    """A record that cannot be used; the message names file, place and expectation."""


def finite_or_none(value):
    """``value`` as a float, or None (JSON null, SQL NULL) for NaN, inf or a missing value."""
    if value is None:
        return None
    value = float(value)
    return value if np.isfinite(value) else None


def json_ready(value):
    """``value`` (nested dicts, lists and tuples) with every NaN or inf float as
    None: JSON has no such numbers, and strict parsers refuse ``NaN``."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return finite_or_none(value)
    return value


@dataclass(frozen=True)
class Record:
    """One passage measured by one or more synchronous deflection sensors.

    Attributes
    ----------
    time : numpy.ndarray
        Sample times [s], strictly increasing.
    channels : dict of str to numpy.ndarray
        Rail deflection per sensor [m], positive downward; NaN where missing.
    valid : dict of str to numpy.ndarray
        Per channel, True where a sample may enter a fit (not missing, not clipped).
    sampling_rate_hz : float
        Nominal sampling rate [Hz].
    metadata : dict
        Header or sidecar keys (``site``, ``rail``, ``train`` ...), as read.
    sensor_x_m : dict of str to float
        Sensor positions along the track [m], positive in the direction of travel.
    source : str
        The file the record was read from.
    notes : tuple of str
        What reading and validation did (unit conversion, masked samples ...).
    """

    time: np.ndarray
    channels: dict
    valid: dict
    sampling_rate_hz: float
    metadata: dict = field(default_factory=dict)
    sensor_x_m: dict = field(default_factory=dict)
    source: str = "<memory>"
    notes: tuple = ()

    @property
    def channel_names(self):
        return list(self.channels)

    def channel_name(self, name=None):
        """Resolve a channel name; ``None`` is allowed only for a single channel."""
        if name is None:
            if len(self.channels) == 1:
                return next(iter(self.channels))
            raise RecordError(
                f"{self.source}: the record has {len(self.channels)} channels "
                f"({', '.join(self.channels)}); choose one with --channel")
        if name not in self.channels:
            # accept the column name with its unit suffix, e.g. 'void_mm'
            base = name.rsplit("_", 1)[0]
            if base in self.channels:
                return base
            raise RecordError(
                f"{self.source}: no channel {name!r}; the record has {', '.join(self.channels)}")
        return name

    def inverted(self, name=None):
        """A copy with the sign of channel ``name`` (all channels if None) flipped,
        for sensors that count downward as negative."""
        names = list(self.channels) if name is None else [self.channel_name(name)]
        channels = {k: (-v if k in names else v) for k, v in self.channels.items()}
        return replace(self, channels=channels,
                       notes=self.notes + tuple(f"{k}: sign inverted on request (--invert)"
                                                for k in names))

    def select(self, name):
        """A single-channel copy holding channel ``name`` only."""
        name = self.channel_name(name)
        x = {name: self.sensor_x_m[name]} if name in self.sensor_x_m else {}
        return replace(self, channels={name: self.channels[name]},
                       valid={name: self.valid[name]}, sensor_x_m=x)
