"""The vehicle-model layer, between ``config``/``physics`` and the analyses.

A config becomes, once, the vehicle every analysis uses: mass (:mod:`.mass`), bending
(:mod:`.bending`), effectors, thrust, aerodynamics and autopilot (:mod:`.vehicle`), frozen
flight points (:mod:`.flight_point`), flight conditions from the source the caller chooses
(:mod:`.conditions`), dispersions (:mod:`.dispersions`), the flown ascent (:mod:`.ascent`)
and the campaign engine (:mod:`.campaign`).  Nothing here imports an analysis or ``io``.
"""
