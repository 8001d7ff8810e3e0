"""What a set of closed-loop runs writes (metrics.csv, series, figures), and those tables read
back value by value."""
