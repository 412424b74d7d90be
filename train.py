"""Train with the RL Zoo from a checkout: ``python train.py --algo offppo --env Walker2d-v4``.

Every flag of ``rl_zoo3.train`` works; see ``python train.py -h``.
"""

from sb3_offppo.zoo import train_main

if __name__ == "__main__":
    train_main()
