"""The live map: a ROS node bridging the team's topics to a page in the browser, and the
same page over a recording (see :mod:`wisar_sim.web.server`)."""
