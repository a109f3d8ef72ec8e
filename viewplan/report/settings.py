"""What ``viewplan report`` runs by default (light: the CLI reads it at start-up)."""

#: ``AGENT:paper`` rows plan with the paper's protocol (the policy alone), plain agent rows with ours.
TABLE_METHODS = ("greedy", "alternating", "sarsa:paper", "watkins-q:paper", "td:paper", "sarsa", "watkins-q", "td",
                 "multistart-greedy", "textbook-greedy", "exact")
FIG8_RCCS = (1.0, 0.98, 0.96, 0.94, 0.92)
#: Where the report departs from :class:`viewplan.spec.JobSpec`'s defaults: the paper's 300-ish
#: candidates at a resolution and budget a two-core machine finishes in hours.
REPORT_DEFAULTS = {"cameras": "sphere:300", "width": 320, "height": 240, "episodes": 2000}
