//! socialstar-report: figures (SVG) and tables for evaluations and training runs.
