"""``python -m tinyoraac``: the commands of the package, one line each (each has its own ``--help``)."""
from __future__ import annotations

import sys

# command -> what it does (the paper's sections: 3 the method, 4.1 the car, 4.2–4.3 offline MuJoCo)
COMMANDS = {
    "car": "train RAAC, D4PG and WCPG on the risky car (Table 2, Section 4.1)",
    "car_exact": "the car's exact return distributions and per-state CVaR improvement",
    "offline": "one offline MuJoCo run: train, select the checkpoint, evaluate (Sections 4.2–4.3)",
    "table": "the sweep behind Table 1 (datasets × rows × seeds), printed beside the paper",
    "budget": "the CPU-budget study, replayed on a finished Table 1 sweep (nothing is trained)",
    "owcpg": "O-WCPG's learned Gaussian return against its rollouts",
    "fidelity": "a run's critic against rollouts from the same dataset states: has it learned the tail?",
    "goals": "the critic, choice and peer goals, read from a finished Table 1 sweep (nothing is trained)",
    "data": "the datasets: list, make, info, table, calibrate, export (D4RL HDF5 or Minari)",
    "behavior": "train and ship the behaviour policies (ARS) of the datasets, or show a shipped one",
    "coursework": "the coursework: list the assignments, start one in a folder, grade a solution",
}


def usage() -> str:
    width = max(map(len, COMMANDS))
    return "\n".join(["usage: python -m tinyoraac.COMMAND [options]   (python -m tinyoraac.COMMAND --help)", "",
                      "commands:"] + [f"  {name:<{width}}  {text}" for name, text in COMMANDS.items()])


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] not in ("-h", "--help"):
        name = argv[0]
        fault = (f"{name} is a module of its own: run python -m tinyoraac.{' '.join(argv)}" if name in COMMANDS else
                 f"unknown command {name!r}; the commands are modules, python -m tinyoraac.COMMAND with COMMAND one "
                 f"of {', '.join(COMMANDS)}")
        print(f"python -m tinyoraac: error: {fault}", file=sys.stderr)
        return 2
    print(usage())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
