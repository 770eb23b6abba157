"""The `balance` command: a thin layer over derive (physics to sympy), codegen (expressions
to files) and sim (judging the files). Nothing below imports it."""
