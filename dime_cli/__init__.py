"""dime: Dexterous Imitation Made Easy.

Teleoperate a four-finger Allegro hand (simulated in MuJoCo or real over CAN) from one RGB camera,
record demonstrations as MCAP episodes, and learn in-hand skills from them.
"""

__version__ = "0.1.0"
