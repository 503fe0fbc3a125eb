model:
  type: momp
  type: momp
