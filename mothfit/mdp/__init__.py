"""The MDP of the paper: its state grid, its actions and its transition kernel.

A state is a grid cell, a heading bin (72 of 5 degrees) and the previous action; an action
one of 19 turn controls (``reference-conventions.md`` sections 1-2, 4). ``grid`` holds the
discretization and every constant of it (dt, speed, cell side, the action edges, the gain K,
the simulation's fog), ``kernel`` the transition kernel P(move, next heading | heading,
action) and the stepping of agents.
"""

from .grid import (
    ACTION_CENTRES,
    ACTION_EDGES,
    CELL_SIDE,
    DT,
    FOG_SIM,
    GAIN,
    HEADING_BIN_DEG,
    KERNEL_ACTION_EDGES,
    MAX_CELLS,
    N_ACTIONS,
    N_HEADINGS,
    SPEED,
    U_MAX,
    U_MIN_ABS,
    Grid,
    GridSpec,
    action_of_control,
    add_grid_options,
    grid_options,
    heading_bin,
    heading_centre,
    wrap_angle,
)
from .kernel import MOVE_DX, MOVE_DY, MOVES, KernelConfig, step_agents, transition_kernel

__all__ = ["DT", "SPEED", "CELL_SIDE", "N_HEADINGS", "HEADING_BIN_DEG", "N_ACTIONS", "U_MAX", "U_MIN_ABS",
    "GAIN", "FOG_SIM", "ACTION_EDGES", "ACTION_CENTRES", "KERNEL_ACTION_EDGES", "MAX_CELLS", "Grid",
    "GridSpec", "add_grid_options", "grid_options", "heading_bin", "heading_centre", "wrap_angle",
    "action_of_control", "MOVES", "MOVE_DX", "MOVE_DY", "KernelConfig", "transition_kernel", "step_agents"]
