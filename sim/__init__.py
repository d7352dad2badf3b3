"""AGV simulator: kinematics, world with random obstacles, range sensor, collisions."""

from sim.kinematics import State
from sim.metrics import Metrics, Trace, compute_metrics
from sim.obstacles import (
    CellObstacle,
    DiscObstacle,
    MovingDisc,
    Obstacle,
    Scenario,
    ScenarioError,
    Walker,
    goal_reachable,
    load_scenario,
    random_obstacles,
    random_walkers,
    save_scenario,
)
from sim.params import SensorParams, SimParams
from sim.sensors import RangeSensor, Scan
from sim.simulator import Collision, Simulator
from sim.world import World

__all__ = [
    "CellObstacle",
    "Collision",
    "DiscObstacle",
    "Metrics",
    "MovingDisc",
    "Obstacle",
    "RangeSensor",
    "Scan",
    "Scenario",
    "ScenarioError",
    "SensorParams",
    "SimParams",
    "Simulator",
    "State",
    "Trace",
    "Walker",
    "World",
    "compute_metrics",
    "goal_reachable",
    "load_scenario",
    "random_obstacles",
    "random_walkers",
    "save_scenario",
]
