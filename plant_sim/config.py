"""The simulated vehicle's configuration, declared once (link.options): how it runs, the
plant, its rudders (the vehicle description both sides read) and the link's faults."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

from link.description import RUDDERS, Rudders
from link.endpoint import WAIT, WaitConfig
from link.faults import FAULTS, FaultSpec, faults_from
from link.options import Options, Section, Table, build
from plant_sim.params import PlantParams
from plant_sim.vehicle import VehicleConfig

VEHICLE = Section("vehicle", VehicleConfig)
PLANT = Section("plant", PlantParams)
OPTIONS = Options(VEHICLE, PLANT, RUDDERS, FAULTS, WAIT)


@dataclass(frozen=True, slots=True)
class Settings:
    """Everything the vehicle process is configured with, built from its tables."""

    vehicle: VehicleConfig
    plant: PlantParams
    faults: FaultSpec | None
    wait: WaitConfig

    @classmethod
    def from_tables(cls, tables: Mapping[str, Table]) -> Settings:
        return cls(build(VehicleConfig, tables.get("vehicle"), "vehicle"), plant_params(tables),
                   faults_from(tables.get("faults")), build(WaitConfig, tables.get("wait"), "wait"))


def plant_params(tables: Mapping[str, Table]) -> PlantParams:
    """The plant of the `plant` and `rudders` tables."""
    rudders = build(Rudders, tables.get("rudders"), "rudders")
    return dataclasses.replace(build(PlantParams, tables.get("plant"), "plant"), rudders=rudders)
