"""The built-in demo session: a Calabogie-like track, a car on it, a washout platform, a seat.

``write_demo_session(path, track, seed)`` writes what ``asreplay synth`` writes (MCAP, topics
of docs/ARCHITECTURE.md); ``synthesize`` returns the same signals as arrays (the ground truth
of the round-trip tests); ``washout.simulate_platform`` is the classical motion cueing algorithm
the importer also uses for vehicle-only logs.
"""

from importers.synth.session import BASE_RATE_HZ, SynthSession, synthesize
from importers.synth.track import TRACKS, Track, get_track
from importers.synth.vehicle import VehicleParameters
from importers.synth.washout import WashoutParameters, simulate_platform
from importers.synth.writer import (
    DECIMATION,
    LATENCY_NS,
    PLATFORM_TOPIC,
    SEAT_TOPIC,
    VEHICLE_TOPIC,
    write_demo_session,
    write_session,
)

__all__ = [
    "BASE_RATE_HZ",
    "DECIMATION",
    "LATENCY_NS",
    "PLATFORM_TOPIC",
    "SEAT_TOPIC",
    "TRACKS",
    "VEHICLE_TOPIC",
    "SynthSession",
    "Track",
    "VehicleParameters",
    "WashoutParameters",
    "get_track",
    "simulate_platform",
    "synthesize",
    "write_demo_session",
    "write_session",
]
