env:
  comm_range: 7.5
  line_of_sight: false
