capacity: 1000000          # Table II buffer length
batch_size: 128            # Table II mini-batch size
