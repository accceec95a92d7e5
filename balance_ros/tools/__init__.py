"""Developer command-line tools: gain-table optimisation, reports and the demo."""
