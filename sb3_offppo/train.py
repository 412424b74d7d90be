"""``python -m sb3_offppo.train``: the RL Zoo's ``train.py`` with OffPolicyPPO registered."""

from sb3_offppo.zoo import train_main

if __name__ == "__main__":
    train_main()
