# CSV only (train.csv, eval.csv in the run folder).
backend: csv
mode: disabled
project: tbde
