"""Hand descriptions (data files) and the MuJoCo models built from them."""

from dime_cli.hand.description import Finger, HandDescription, load_hand, parse_hand

__all__ = ["Finger", "HandDescription", "load_hand", "parse_hand"]
