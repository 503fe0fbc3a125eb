data:
  ? [a, b]
  : 1
