"""Loop analysis of the cascade (§IV-E, §V tests 4-6): margins, Bode, Nyquist, root loci, closed-loop
poles with the ideal and the actual inner loop, stability maps over the outer gains confirmed by
nonlinear runs, and the friction limit cycle by a describing function.

Layer: beside ``coupling`` and ``validate``, which it cannot import (independent siblings); it may
import ``sim`` and everything below."""

from .core import TEST5_SLICES, analyze, friction_limit_cycles, public, summary_text
from .limit_cycle import (
                          friction_limit_cycle,
                          friction_path,
                          relay_describing_function,
                          relay_limit_cycles,
                          simulated_limit_cycle,
)
from .loops import (
                          LoopSpec,
                          analyze_loops,
                          critical_gains,
                          gain_locus_tf,
                          inner_loop_tf,
                          loop_spec,
                          margins,
                          outer_loop_tf,
                          outer_plant_tf,
                          root_locus,
)
from .maps import batch_outcomes, boundary_crossing, confirm_map, max_real_part, stability_map

__all__ = ["TEST5_SLICES", "analyze_loops", "analyze", "batch_outcomes", "boundary_crossing", "confirm_map", "critical_gains",
           "friction_limit_cycle", "friction_limit_cycles", "friction_path", "gain_locus_tf", "inner_loop_tf",
           "loop_spec", "LoopSpec", "margins", "max_real_part", "outer_loop_tf", "outer_plant_tf", "public",
           "relay_describing_function", "relay_limit_cycles", "root_locus", "simulated_limit_cycle",
           "stability_map", "summary_text"]
