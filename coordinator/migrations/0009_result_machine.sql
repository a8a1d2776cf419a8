-- The machine behind each result (issue 29): the CPU's model name and the kernel's
-- instruction-set build the worker ran, so that a report can say which builds and CPUs
-- computed it. Results stored before this migration have neither ('').
ALTER TABLE results ADD COLUMN cpu TEXT NOT NULL DEFAULT '';
ALTER TABLE results ADD COLUMN isa TEXT NOT NULL DEFAULT '';
