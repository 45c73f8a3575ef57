def main():
    print("rig")
