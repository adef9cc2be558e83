"""The risk-aware trajectory predictor. Reads recorded Parquet tables; knows nothing of SUMO."""
