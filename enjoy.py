"""Run a trained agent from a checkout: ``python enjoy.py --algo offppo --env Walker2d-v4 -f logs/``.

Every flag of ``rl_zoo3.enjoy`` works; see ``python enjoy.py -h``.
"""

from sb3_offppo.zoo import enjoy_main

if __name__ == "__main__":
    enjoy_main()
