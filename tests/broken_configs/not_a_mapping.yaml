# fault: the document is a list, not a mapping
- robot: panda
