"""The obstacle separation planner: one pure function per equation of the paper."""
