def main():
    print("clock")
