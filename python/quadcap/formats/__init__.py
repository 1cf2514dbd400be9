"""Results files: one module per format (its writer, its reader and its key names), on top of
`hdf5` (atomic creation, root attributes, the `time` dimension scale, one error path for reading).

| kind          | module          | written by                  |
| ------------- | --------------- | --------------------------- |
| simulation    | `simulation`    | `quadcap simulate`          |
| replay        | `replay`        | `quadcap replay` (+ CSV)    |
| epsilon       | `epsilon`       | `quadcap epsilon`           |
| fit           | `fit`           | `quadcap fit-rho`           |
| CSV series    | `series_csv`    | `quadcap export`            |
| PX4 ULog      | `ulog`          | `quadcap simulate` (+ ULog) |
"""
