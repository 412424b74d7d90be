"""``python -m sb3_offppo.enjoy``: the RL Zoo's ``enjoy.py`` with OffPolicyPPO registered."""

from sb3_offppo.zoo import enjoy_main

if __name__ == "__main__":
    enjoy_main()
