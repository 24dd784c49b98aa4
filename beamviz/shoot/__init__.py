"""The CPU photon shooter: light paths through media and surfaces, stored as photon beams."""
