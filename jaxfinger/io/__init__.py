"""Input and output: atomic files, checkpoints, provenance, progress lines, manifests and the
persistent compilation cache.

- `files`: writes that a crash never leaves half done, and writability checks;
- `checkpoint`: atomic checkpoints of pytrees of arrays in one `.npz` file;
- `provenance`: strict-JSON records of every parameter, seed, version and the machine;
- `progress`: progress lines for iterative work, on a terminal or in a notebook;
- `manifest`: what a command wrote into a folder, and the rules for writing there again;
- `compile_cache`: JAX's persistent compilation cache, on by default;
- `fingerprint`: short digests of what defines a problem, so a checkpoint can be checked;
- `numbers`: range checks of the numbers a user gives (seeds, memory);
- `processes`: the process layout of a run, and reading arrays that several processes hold.
"""
